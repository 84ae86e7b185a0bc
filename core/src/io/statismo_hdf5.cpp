// Statismo files through libhdf5 (Debian's libhdf5-dev, serial): reading into a StatismoContent and
// writing statismo 0.9 (see rmorph/io/statismo.hpp). HDF5 calls are serialised by one mutex (the
// serial library is not thread-safe) and its automatic error printing is off: failures become one
// message naming the dataset.
#include <hdf5.h>

#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <mutex>
#include <string>
#include <utility>

#include <nlohmann/json.hpp>

#include "rmorph/io/file.hpp"
#include "rmorph/io/statismo.hpp"

#if defined(__has_feature)
#if __has_feature(address_sanitizer)
#define RMORPH_LSAN 1
#endif
#endif
#if defined(__SANITIZE_ADDRESS__)
#define RMORPH_LSAN 1
#endif
#ifdef RMORPH_LSAN
// LeakSanitizer: libhdf5 1.10 (Debian's) leaks small blocks on the error paths of some corrupt files
// (found by tools/fuzz's statismo harness: e.g. 2,120 bytes in 5 blocks from inside the library for one
// input). Those are the library's and cannot be freed from outside; rmorph's own allocations stay checked.
extern "C" const char* __lsan_default_suppressions() { return "leak:libhdf5_serial.so\n"; }
#endif

namespace rmorph::io {
namespace {

std::mutex& hdf5_mutex() {
  static std::mutex m;
  return m;
}

/// Owns one HDF5 identifier and closes it with the matching H5?close.
class Handle {
 public:
  Handle() = default;
  Handle(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  Handle(Handle&& o) noexcept : id_(std::exchange(o.id_, H5I_INVALID_HID)), close_(o.close_) {}
  Handle& operator=(Handle&& o) noexcept {
    if (this != &o) {
      reset();
      id_ = std::exchange(o.id_, H5I_INVALID_HID);
      close_ = o.close_;
    }
    return *this;
  }
  ~Handle() { reset(); }
  [[nodiscard]] hid_t get() const { return id_; }
  [[nodiscard]] bool valid() const { return id_ >= 0; }

 private:
  void reset() {
    if (id_ >= 0 && close_ != nullptr) close_(id_);
    id_ = H5I_INVALID_HID;
  }
  hid_t id_ = H5I_INVALID_HID;
  herr_t (*close_)(hid_t) = nullptr;
};

/// Turns HDF5's error printing off for the calls made while it lives (restoring it after).
class QuietErrors {
 public:
  QuietErrors() {
    H5Eget_auto2(H5E_DEFAULT, &func_, &data_);
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  }
  ~QuietErrors() { H5Eset_auto2(H5E_DEFAULT, func_, data_); }
  QuietErrors(const QuietErrors&) = delete;
  QuietErrors& operator=(const QuietErrors&) = delete;

 private:
  H5E_auto2_t func_ = nullptr;
  void* data_ = nullptr;
};

/// Whether every component of "a/b/c" exists as a link (H5Lexists needs the parents to exist).
bool exists(hid_t file, const std::string& path) {
  std::size_t pos = 0;
  while (true) {
    const std::size_t slash = path.find('/', pos);
    const std::string prefix = path.substr(0, slash);
    if (H5Lexists(file, prefix.c_str(), H5P_DEFAULT) <= 0) return false;
    if (slash == std::string::npos) return true;
    pos = slash + 1;
  }
}

/// Reads datasets of one open file; `budget` bounds what a dataset may allocate (see open_dataset).
class Reader {
 public:
  Reader(hid_t file, std::uint64_t file_bytes) : file_(file), file_bytes_(file_bytes) {}

  [[nodiscard]] bool has(const std::string& path) const { return exists(file_, path); }

  /// A numeric dataset of up to 2 dimensions, converted to float by HDF5.
  StatusOr<StatismoArray> floats(const std::string& path) const {
    RMORPH_ASSIGN_OR_RETURN(Opened d, open_dataset(path, /*numeric=*/true));
    StatismoArray a;
    a.dims = d.dims;
    a.values.resize(d.elements);
    if (d.elements > 0 &&
        H5Dread(d.set.get(), H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, a.values.data()) < 0) {
      return invalid_data(path + ": cannot read its values (corrupt data?)");
    }
    return a;
  }

  StatusOr<std::vector<std::int64_t>> integers(const std::string& path, std::vector<std::uint64_t>* dims) const {
    RMORPH_ASSIGN_OR_RETURN(Opened d, open_dataset(path, /*numeric=*/true));
    *dims = d.dims;
    std::vector<std::int64_t> v(d.elements);
    if (d.elements > 0 &&
        H5Dread(d.set.get(), H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()) < 0) {
      return invalid_data(path + ": cannot read its values as integers");
    }
    return v;
  }

  /// A scalar stored with shape () or (1,).
  StatusOr<double> scalar(const std::string& path) const {
    RMORPH_ASSIGN_OR_RETURN(Opened d, open_dataset(path, /*numeric=*/true));
    if (d.elements != 1) return invalid_data(path + " has " + std::to_string(d.elements) + " values, expected one");
    double x = 0;
    if (H5Dread(d.set.get(), H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, &x) < 0) {
      return invalid_data(path + ": cannot read its value");
    }
    return x;
  }

  /// A string (fixed or variable length), scalar or of shape (1,).
  StatusOr<std::string> string(const std::string& path) const {
    RMORPH_ASSIGN_OR_RETURN(Opened d, open_dataset(path, /*numeric=*/false));
    if (d.elements != 1) return invalid_data(path + " has " + std::to_string(d.elements) + " strings, expected one");
    Handle type(H5Dget_type(d.set.get()), H5Tclose);
    if (!type.valid()) return invalid_data(path + ": cannot read its type");
    if (H5Tis_variable_str(type.get()) > 0) {
      Handle mem(H5Tcopy(H5T_C_S1), H5Tclose);
      H5Tset_size(mem.get(), H5T_VARIABLE);
      char* text = nullptr;
      if (H5Dread(d.set.get(), mem.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, &text) < 0 || text == nullptr) {
        return invalid_data(path + ": cannot read the string");
      }
      std::string s(text);
      H5free_memory(text);
      return s;
    }
    const std::size_t size = H5Tget_size(type.get());
    if (size == 0 || size > (64u << 20)) return invalid_data(path + ": a string of " + std::to_string(size) + " bytes");
    std::string s(size, '\0');
    Handle mem(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(mem.get(), size);
    if (H5Dread(d.set.get(), mem.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, s.data()) < 0) {
      return invalid_data(path + ": cannot read the string");
    }
    s.resize(std::strlen(s.c_str()));
    return s;
  }

 private:
  struct Opened {
    Handle set;
    std::vector<std::uint64_t> dims;
    std::uint64_t elements = 0;
  };

  StatusOr<Opened> open_dataset(const std::string& path, bool numeric) const {
    if (!has(path)) return invalid_data(path + " is missing");
    if (H5Oexists_by_name(file_, path.c_str(), H5P_DEFAULT) <= 0) return invalid_data(path + " is a dangling link");
    Opened d;
    d.set = Handle(H5Dopen2(file_, path.c_str(), H5P_DEFAULT), H5Dclose);
    if (!d.set.valid()) return invalid_data(path + " is not a dataset");
    Handle type(H5Dget_type(d.set.get()), H5Tclose);
    if (!type.valid()) return invalid_data(path + ": cannot read its type");
    const H5T_class_t cls = H5Tget_class(type.get());
    if (numeric && cls != H5T_FLOAT && cls != H5T_INTEGER) return invalid_data(path + " is not numeric");
    if (!numeric && cls != H5T_STRING) return invalid_data(path + " is not a string");
    // A number is 1 to 16 bytes (long double at most); a corrupt type claiming more makes libhdf5 size its
    // conversion buffer from it (the fuzzer found 4 GB asked for one scalar).
    const std::size_t type_bytes = H5Tget_size(type.get());
    if (numeric && (type_bytes == 0 || type_bytes > 16)) {
      return invalid_data(path + ": a number of " + std::to_string(type_bytes) + " bytes (corrupt type?)");
    }
    Handle space(H5Dget_space(d.set.get()), H5Sclose);
    if (!space.valid()) return invalid_data(path + ": cannot read its dataspace");
    const int rank = H5Sget_simple_extent_ndims(space.get());
    if (rank < 0 || rank > 2) return invalid_data(path + " has " + std::to_string(rank) + " dimensions, expected at most 2");
    hsize_t dims[2] = {1, 1};
    if (rank > 0 && H5Sget_simple_extent_dims(space.get(), dims, nullptr) < 0) {
      return invalid_data(path + ": cannot read its dimensions");
    }
    d.elements = 1;
    for (int i = 0; i < rank; ++i) {
      d.dims.push_back(dims[i]);
      if (dims[i] != 0 && d.elements > std::numeric_limits<std::uint64_t>::max() / dims[i]) {
        return invalid_data(path + ": its dimensions overflow");
      }
      d.elements *= dims[i];
    }
    // A dataset may not claim far more than the file holds: compressed data rarely shrinks 1000×, and
    // 2^31 values (8 GB as float) is beyond any face model.
    const double bytes = 4.0 * static_cast<double>(d.elements);
    if (d.elements > (std::uint64_t{1} << 31) || bytes > 1000.0 * static_cast<double>(file_bytes_) + 64.0 * (1 << 20)) {
      return invalid_data(path + " claims " + std::to_string(d.elements) + " values, far more than the file's " +
                          std::to_string(file_bytes_) + " bytes hold");
    }
    return d;
  }

  hid_t file_;
  std::uint64_t file_bytes_;
};

Status read_version(const Reader& r, const std::string& prefix, int* major, int* minor) {
  const std::string mj = prefix + "version/majorVersion", mn = prefix + "version/minorVersion";
  if (!r.has(mj) || !r.has(mn)) return ok_status();
  RMORPH_ASSIGN_OR_RETURN(const double a, r.scalar(mj));
  RMORPH_ASSIGN_OR_RETURN(const double b, r.scalar(mn));
  if (!(a >= 0 && a < 1000 && b >= 0 && b < 1000)) return invalid_data(prefix + "version is not a version number");
  *major = static_cast<int>(a);
  *minor = static_cast<int>(b);
  return ok_status();
}

StatusOr<std::optional<StatismoGroup>> read_group(const Reader& r, const std::string& name) {
  if (!r.has(name + "/model/mean")) return std::optional<StatismoGroup>();
  StatismoGroup g;
  const std::string m = name + "/model/";
  RMORPH_ASSIGN_OR_RETURN(g.mean, r.floats(m + "mean"));
  RMORPH_ASSIGN_OR_RETURN(g.basis, r.floats(m + "pcaBasis"));
  RMORPH_ASSIGN_OR_RETURN(g.variance, r.floats(m + "pcaVariance"));
  RMORPH_ASSIGN_OR_RETURN(g.noise_variance, r.scalar(m + "noiseVariance"));
  const std::string rep = name + "/representer/";
  if (r.has(rep + "points")) {
    RMORPH_ASSIGN_OR_RETURN(g.points, r.floats(rep + "points"));
  }
  if (name == "shape" || r.has(rep + "cells")) {
    RMORPH_ASSIGN_OR_RETURN(g.cells, r.integers(rep + "cells", &g.cell_dims));
  }
  RMORPH_RETURN_IF_ERROR(read_version(r, name + "/", &g.major_version, &g.minor_version));
  return std::optional<StatismoGroup>(std::move(g));
}

StatusOr<StatismoContent> read_content(hid_t file, std::uint64_t file_bytes) {
  const Reader r(file, file_bytes);
  StatismoContent c;
  RMORPH_RETURN_IF_ERROR(read_version(r, "", &c.major_version, &c.minor_version));
  RMORPH_ASSIGN_OR_RETURN(c.shape, read_group(r, "shape"));
  if (!c.shape) return invalid_data("shape/model/mean is missing: not a statismo shape model");
  RMORPH_ASSIGN_OR_RETURN(c.color, read_group(r, "color"));
  RMORPH_ASSIGN_OR_RETURN(c.expression, read_group(r, "expression"));
  if (r.has("metadata/landmarks/json")) {
    RMORPH_ASSIGN_OR_RETURN(c.landmarks_json, r.string("metadata/landmarks/json"));
  } else if (r.has("metadata/landmarks/text")) {
    RMORPH_ASSIGN_OR_RETURN(c.landmarks_text, r.string("metadata/landmarks/text"));
  }
  if (r.has("metadata/rmorph/unit")) {
    RMORPH_ASSIGN_OR_RETURN(c.unit, r.string("metadata/rmorph/unit"));
  }
  return c;
}

/// File image callbacks (HDF5's H5FD_file_image_callbacks_t) that hand HDF5 the caller's bytes in place,
/// read-only: every "allocation" of the image is the image itself, copies onto itself are no-ops, growth
/// fails, frees do nothing. The bytes outlive the file (the caller closes it before returning).
struct InPlaceImage {
  const std::uint8_t* data;
  std::size_t size;

  static void* malloc(std::size_t size, H5FD_file_image_op_t, void* udata) {
    auto* self = static_cast<InPlaceImage*>(udata);
    return size == self->size ? const_cast<std::uint8_t*>(self->data) : nullptr;
  }
  static void* memcpy(void* dest, const void* src, std::size_t size, H5FD_file_image_op_t, void* udata) {
    auto* self = static_cast<InPlaceImage*>(udata);
    return dest == src && dest == self->data && size == self->size ? dest : nullptr;
  }
  static void* realloc(void*, std::size_t, H5FD_file_image_op_t, void*) { return nullptr; }
  static herr_t free(void*, H5FD_file_image_op_t, void*) { return 0; }
  static void* udata_copy(void* udata) { return udata; }
  static herr_t udata_free(void*) { return 0; }
};

/// The 8-byte HDF5 signature at offset 0 (a user block can move it; statismo files have none).
bool looks_like_hdf5(std::span<const std::uint8_t> head) {
  static const std::uint8_t sig[8] = {0x89, 'H', 'D', 'F', '\r', '\n', 0x1a, '\n'};
  return head.size() >= 8 && std::memcmp(head.data(), sig, 8) == 0;
}

// ------------------------------------------------------------------------------------------------
// Writing

class Writer {
 public:
  explicit Writer(hid_t file) : file_(file) {}

  Status group(const std::string& path) {
    if (exists(file_, path)) return ok_status();
    Handle g(H5Gcreate2(file_, path.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
    return g.valid() ? ok_status() : io_error("cannot create the HDF5 group " + path);
  }

  /// float32 dataset of rank 0 (dims empty), 1 or 2 from row-major values.
  Status floats(const std::string& path, const std::vector<hsize_t>& dims, const float* values) {
    return dataset(path, dims, H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, values);
  }
  Status ints(const std::string& path, const std::vector<hsize_t>& dims, const std::int32_t* values) {
    return dataset(path, dims, H5T_STD_I32LE, H5T_NATIVE_INT32, values);
  }
  /// A fixed-length, NUL-terminated ASCII string of shape (1,), as scalismo-faces writes them.
  Status string(const std::string& path, const std::string& text) {
    Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(type.get(), text.size() + 1);
    H5Tset_strpad(type.get(), H5T_STR_NULLTERM);
    const hsize_t one = 1;
    Handle space(H5Screate_simple(1, &one, nullptr), H5Sclose);
    Handle set(H5Dcreate2(file_, path.c_str(), type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Dclose);
    if (!set.valid() || H5Dwrite(set.get(), type.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, text.c_str()) < 0) {
      return io_error("cannot write the HDF5 dataset " + path);
    }
    return ok_status();
  }
  Status string_attribute(const std::string& object, const char* name, const std::string& text) {
    Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(type.get(), text.size() + 1);
    const hsize_t one = 1;
    Handle space(H5Screate_simple(1, &one, nullptr), H5Sclose);
    Handle attr(H5Acreate_by_name(file_, object.c_str(), name, type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT,
                                  H5P_DEFAULT), H5Aclose);
    if (!attr.valid() || H5Awrite(attr.get(), type.get(), text.c_str()) < 0) {
      return io_error("cannot write the HDF5 attribute " + object + "@" + name);
    }
    return ok_status();
  }

 private:
  Status dataset(const std::string& path, const std::vector<hsize_t>& dims, hid_t file_type, hid_t mem_type,
                 const void* values) {
    Handle space(dims.empty() ? H5Screate(H5S_SCALAR)
                              : H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr), H5Sclose);
    Handle set(H5Dcreate2(file_, path.c_str(), file_type, space.get(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Dclose);
    if (!set.valid() || H5Dwrite(set.get(), mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, values) < 0) {
      return io_error("cannot write the HDF5 dataset " + path);
    }
    return ok_status();
  }
  hid_t file_;
};

Status write_version(Writer& w, const std::string& prefix) {
  RMORPH_RETURN_IF_ERROR(w.group(prefix + "version"));
  const std::int32_t major = 0, minor = 9;
  RMORPH_RETURN_IF_ERROR(w.ints(prefix + "version/majorVersion", {}, &major));
  return w.ints(prefix + "version/minorVersion", {}, &minor);
}

/// One group: mean, U = C / w (orthonormal; a zero-variance column is written as zeros), λ = w², σ², and
/// the representer (the neutral mean shape and the triangles).
Status write_group(Writer& w, const std::string& name, const model::LinearModel& lm, const VectorXf& mean,
                   const Matrix3Xf& points, const Matrix3Xi& cells, const char* representer_name) {
  RMORPH_RETURN_IF_ERROR(w.group(name));
  RMORPH_RETURN_IF_ERROR(w.group(name + "/model"));
  const auto d = static_cast<hsize_t>(lm.dim());
  const auto k = static_cast<hsize_t>(lm.components());
  RMORPH_RETURN_IF_ERROR(w.floats(name + "/model/mean", {d}, mean.data()));
  Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> u(lm.dim(), lm.components());
  std::vector<float> variance(k);
  for (Eigen::Index j = 0; j < lm.components(); ++j) {
    const double wj = lm.w[j];
    u.col(j) = wj > 0 ? (lm.basis.col(j).cast<double>() / wj).cast<float>().eval() : VectorXf::Zero(lm.dim()).eval();
    variance[static_cast<std::size_t>(j)] = static_cast<float>(wj * wj);
  }
  RMORPH_RETURN_IF_ERROR(w.floats(name + "/model/pcaBasis", {d, k}, u.data()));
  RMORPH_RETURN_IF_ERROR(w.floats(name + "/model/pcaVariance", {k}, variance.data()));
  const float noise = static_cast<float>(lm.sigma2);
  RMORPH_RETURN_IF_ERROR(w.floats(name + "/model/noiseVariance", {}, &noise));
  const std::string rep = name + "/representer";
  RMORPH_RETURN_IF_ERROR(w.group(rep));
  // 3 × n and 3 × t, row-major: the transposes of Eigen's column-major 3 × n.
  const Eigen::Matrix<float, 3, Eigen::Dynamic, Eigen::RowMajor> p = points;
  const Eigen::Matrix<std::int32_t, 3, Eigen::Dynamic, Eigen::RowMajor> c = cells;
  RMORPH_RETURN_IF_ERROR(w.floats(rep + "/points", {3, static_cast<hsize_t>(points.cols())}, p.data()));
  RMORPH_RETURN_IF_ERROR(w.ints(rep + "/cells", {3, static_cast<hsize_t>(cells.cols())}, c.data()));
  RMORPH_RETURN_IF_ERROR(w.string_attribute(rep, "datasetType", "POLYGON_MESH"));
  RMORPH_RETURN_IF_ERROR(w.string_attribute(rep, "name", representer_name));
  if (name == "color") RMORPH_RETURN_IF_ERROR(w.string(rep + "/colorspace", "RGB"));
  return write_version(w, name + "/");
}

Status write_catalog(Writer& w, const std::string& entry, const std::string& path, const std::string& type) {
  RMORPH_RETURN_IF_ERROR(w.group("catalog/" + entry));
  RMORPH_RETURN_IF_ERROR(w.string("catalog/" + entry + "/modelPath", path));
  return w.string("catalog/" + entry + "/modelType", type);
}

StatusOr<std::vector<std::uint8_t>> write_image(const model::MorphableModel& model) {
  // An in-memory file (core driver, no backing store), whose image then goes through write_file_atomic.
  Handle fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
  H5Pset_fapl_core(fapl.get(), 1 << 20, /*backing_store=*/0);
  Handle file(H5Fcreate("rmorph-statismo.h5", H5F_ACC_TRUNC, H5P_DEFAULT, fapl.get()), H5Fclose);
  if (!file.valid()) return io_error("cannot create an HDF5 file in memory");
  Writer w(file.get());
  RMORPH_RETURN_IF_ERROR(write_version(w, ""));
  const VectorXf neutral = model.has_expression() ? VectorXf(model.shape.mean - model.expression.mean) : model.shape.mean;
  const Matrix3Xf points = model::unflatten(neutral);
  RMORPH_RETURN_IF_ERROR(write_group(w, "shape", model.shape, neutral, points, model.triangles,
                                     "gravis::MeshShapeRepresenter"));
  RMORPH_RETURN_IF_ERROR(w.group("catalog"));
  RMORPH_RETURN_IF_ERROR(write_catalog(w, "MorphableModel", "/", "CUSTOM_MODEL"));
  RMORPH_RETURN_IF_ERROR(write_catalog(w, "MorphableModel.shape", "/shape", "POLYGON_MESH_MODEL"));
  if (model.has_texture()) {
    RMORPH_RETURN_IF_ERROR(write_group(w, "color", model.texture, model.texture.mean, points, model.triangles,
                                       "gravis::MeshColorRepresenter"));
    RMORPH_RETURN_IF_ERROR(write_catalog(w, "MorphableModel.color", "/color", "POLYGON_MESH_DATA_MODEL"));
  }
  if (model.has_expression()) {
    RMORPH_RETURN_IF_ERROR(write_group(w, "expression", model.expression, model.expression.mean, points,
                                       model.triangles, "gravis::MeshExpressionRepresenter"));
    RMORPH_RETURN_IF_ERROR(write_catalog(w, "MorphableModel.expression", "/expression", "POLYGON_MESH_DATA_MODEL"));
  }
  // The unit, which statismo has no place for, in rmorph's own group (readers that do not know it skip it).
  RMORPH_RETURN_IF_ERROR(w.group("metadata"));
  RMORPH_RETURN_IF_ERROR(w.group("metadata/rmorph"));
  RMORPH_RETURN_IF_ERROR(w.string("metadata/rmorph/unit", model.unit));
  if (!model.landmarks.empty()) {
    nlohmann::json lm = nlohmann::json::array();
    for (const model::Landmark& l : model.landmarks) {
      lm.push_back({{"id", l.name}, {"coordinates", {l.point.x(), l.point.y(), l.point.z()}}});
    }
    RMORPH_RETURN_IF_ERROR(w.group("metadata/landmarks"));
    RMORPH_RETURN_IF_ERROR(w.string("metadata/landmarks/json", lm.dump()));
  }
  if (H5Fflush(file.get(), H5F_SCOPE_GLOBAL) < 0) return io_error("cannot flush the HDF5 file in memory");
  const ssize_t size = H5Fget_file_image(file.get(), nullptr, 0);
  if (size <= 0) return io_error("cannot take the HDF5 file's image");
  std::vector<std::uint8_t> bytes(static_cast<std::size_t>(size));
  if (H5Fget_file_image(file.get(), bytes.data(), bytes.size()) != size) return io_error("cannot take the HDF5 file's image");
  return bytes;
}

}  // namespace

namespace {

StatusOr<StatismoContent> read_content_from_path(const std::string& path) {
  const QuietErrors quiet;
  // The signature first, for a clear message on anything that is not HDF5 (libhdf5 would only say that
  // it cannot open the file), and the size for the allocation bound.
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) return not_found("is a directory, not a file");
  std::uint8_t head[8] = {};
  std::size_t got = 0;
  if (std::FILE* f = std::fopen(path.c_str(), "rb"); f != nullptr) {
    got = std::fread(head, 1, sizeof head, f);
    std::fclose(f);
  } else {
    const bool missing = errno == ENOENT;
    return Status{missing ? StatusCode::kNotFound : StatusCode::kIoError,
                  std::string("cannot open (") + std::strerror(errno) + ")"};
  }
  const std::uintmax_t size = std::filesystem::file_size(path, ec);
  if (ec || size == 0) return invalid_data("empty file");
  if (!looks_like_hdf5(std::span<const std::uint8_t>(head, got))) return invalid_data("not an HDF5 file (no HDF5 signature)");
  Handle file(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (!file.valid()) return invalid_data("not a readable HDF5 file (truncated or corrupt?)");
  return read_content(file.get(), static_cast<std::uint64_t>(size));
}

StatusOr<StatismoContent> read_content_from_bytes(std::span<const std::uint8_t> bytes) {
  const QuietErrors quiet;
  if (bytes.empty()) return invalid_data("empty file");
  if (!looks_like_hdf5(bytes)) return invalid_data("not an HDF5 file (no HDF5 signature)");
  // Opened in place, read-only: HDF5 neither copies nor frees the bytes (InPlaceImage). With a copy
  // (H5Pset_file_image's default), every image whose open failed stayed allocated: the statismo fuzzer
  // ran out of 2 GB after 699 broken inputs; H5LTopen_file_image leaks its callback data the same way.
  InPlaceImage image{bytes.data(), bytes.size()};
  Handle fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
  H5FD_file_image_callbacks_t callbacks = {&InPlaceImage::malloc, &InPlaceImage::memcpy, &InPlaceImage::realloc,
                                           &InPlaceImage::free, &InPlaceImage::udata_copy, &InPlaceImage::udata_free,
                                           &image};
  if (!fapl.valid() || H5Pset_fapl_core(fapl.get(), 1 << 16, /*backing_store=*/0) < 0 ||
      H5Pset_file_image_callbacks(fapl.get(), &callbacks) < 0 ||
      H5Pset_file_image(fapl.get(), const_cast<std::uint8_t*>(bytes.data()), bytes.size()) < 0) {
    return invalid_data("cannot hand the bytes to HDF5");
  }
  Handle file(H5Fopen("rmorph-image.h5", H5F_ACC_RDONLY, fapl.get()), H5Fclose);
  if (!file.valid()) return invalid_data("not a readable HDF5 file (truncated or corrupt?)");
  return read_content(file.get(), bytes.size());
}

// ------------------------------------------------------------------------------------------------
// Isolation: libhdf5 1.10 crashes on some corrupt files (the statismo fuzzer found a NULL read in
// H5F__accum_read under H5G__stab_lookup within a minute). So natively the library reads in a forked
// child, which sends the content (or its Status) back through a pipe; a child that dies is one message.

class FdWriter {
 public:
  explicit FdWriter(int fd) : fd_(fd) {}
  void bytes(const void* p, std::size_t n) {
    const auto* c = static_cast<const std::uint8_t*>(p);
    while (n > 0 && ok_) {
      const ssize_t w = ::write(fd_, c, std::min<std::size_t>(n, 1 << 20));
      if (w < 0 && errno == EINTR) continue;
      if (w <= 0) { ok_ = false; return; }
      c += w, n -= static_cast<std::size_t>(w);
    }
  }
  template <typename T> void pod(T v) { bytes(&v, sizeof v); }
  void string(const std::string& s) { pod<std::uint64_t>(s.size()), bytes(s.data(), s.size()); }
  void array(const StatismoArray& a) {
    pod<std::uint64_t>(a.dims.size());
    for (const auto d : a.dims) pod<std::uint64_t>(d);
    pod<std::uint64_t>(a.values.size());
    bytes(a.values.data(), a.values.size() * sizeof(float));
  }
 private:
  int fd_;
  bool ok_ = true;
};

class FdReader {
 public:
  explicit FdReader(int fd) : fd_(fd) {}
  bool bytes(void* p, std::size_t n) {
    auto* c = static_cast<std::uint8_t*>(p);
    while (n > 0) {
      const ssize_t r = ::read(fd_, c, std::min<std::size_t>(n, 1 << 20));
      if (r < 0 && errno == EINTR) continue;
      if (r <= 0) return false;
      c += r, n -= static_cast<std::size_t>(r);
    }
    return true;
  }
  template <typename T> bool pod(T* v) { return bytes(v, sizeof *v); }
  bool count(std::uint64_t* n, std::uint64_t limit) { return pod(n) && *n <= limit; }
  bool string(std::string* s) {
    std::uint64_t n = 0;
    if (!count(&n, std::uint64_t{1} << 32)) return false;
    s->resize(static_cast<std::size_t>(n));
    return bytes(s->data(), s->size());
  }
  bool array(StatismoArray* a) {
    std::uint64_t rank = 0, n = 0;
    if (!count(&rank, 2)) return false;
    a->dims.resize(static_cast<std::size_t>(rank));
    for (auto& d : a->dims) {
      if (!pod(&d)) return false;
    }
    if (!count(&n, std::uint64_t{1} << 31)) return false;
    a->values.resize(static_cast<std::size_t>(n));
    return bytes(a->values.data(), a->values.size() * sizeof(float));
  }
 private:
  int fd_;
};

void send(FdWriter& w, const StatusOr<StatismoContent>& r) {
  w.pod<std::uint8_t>(r.ok() ? 1 : 0);
  if (!r.ok()) {
    w.pod<std::int32_t>(static_cast<std::int32_t>(r.status().code()));
    w.string(r.status().message());
    return;
  }
  const StatismoContent& c = *r;
  w.pod<std::int32_t>(c.major_version), w.pod<std::int32_t>(c.minor_version);
  for (const auto* g : {&c.shape, &c.color, &c.expression}) {
    w.pod<std::uint8_t>(g->has_value() ? 1 : 0);
    if (!g->has_value()) continue;
    const StatismoGroup& x = **g;
    w.array(x.mean), w.array(x.basis), w.array(x.variance), w.pod<double>(x.noise_variance), w.array(x.points);
    w.pod<std::uint64_t>(x.cell_dims.size());
    for (const auto d : x.cell_dims) w.pod<std::uint64_t>(d);
    w.pod<std::uint64_t>(x.cells.size());
    w.bytes(x.cells.data(), x.cells.size() * sizeof(std::int64_t));
    w.pod<std::int32_t>(x.major_version), w.pod<std::int32_t>(x.minor_version);
  }
  w.string(c.landmarks_json), w.string(c.landmarks_text), w.string(c.unit);
}

StatusOr<StatismoContent> receive(FdReader& r) {
  const Status broken = internal_error("the HDF5 reader process sent an incomplete answer");
  std::uint8_t ok = 0;
  if (!r.pod(&ok)) return broken;
  if (ok == 0) {
    std::int32_t code = 0;
    std::string message;
    if (!r.pod(&code) || !r.string(&message)) return broken;
    return Status(static_cast<StatusCode>(code), message);
  }
  StatismoContent c;
  if (!r.pod(&c.major_version) || !r.pod(&c.minor_version)) return broken;
  for (auto* g : {&c.shape, &c.color, &c.expression}) {
    std::uint8_t present = 0;
    if (!r.pod(&present)) return broken;
    if (present == 0) continue;
    StatismoGroup x;
    std::uint64_t rank = 0, n = 0;
    if (!r.array(&x.mean) || !r.array(&x.basis) || !r.array(&x.variance) || !r.pod(&x.noise_variance) ||
        !r.array(&x.points) || !r.count(&rank, 2)) {
      return broken;
    }
    x.cell_dims.resize(static_cast<std::size_t>(rank));
    for (auto& d : x.cell_dims) {
      if (!r.pod(&d)) return broken;
    }
    if (!r.count(&n, std::uint64_t{1} << 31)) return broken;
    x.cells.resize(static_cast<std::size_t>(n));
    if (!r.bytes(x.cells.data(), x.cells.size() * sizeof(std::int64_t)) || !r.pod(&x.major_version) ||
        !r.pod(&x.minor_version)) {
      return broken;
    }
    *g = std::move(x);
  }
  if (!r.string(&c.landmarks_json) || !r.string(&c.landmarks_text) || !r.string(&c.unit)) return broken;
  return c;
}

/// `read` run in a forked child (see above); the parent returns what it sent, or a message when it died.
template <typename Read>
StatusOr<StatismoContent> isolated(Read read) {
  const std::lock_guard<std::mutex> lock(hdf5_mutex());
  int fds[2];
  if (::pipe(fds) != 0) return io_error(std::string("cannot start the HDF5 reader (pipe: ") + std::strerror(errno) + ")");
  std::fflush(nullptr);
  const pid_t pid = ::fork();
  if (pid < 0) {
    ::close(fds[0]), ::close(fds[1]);
    return io_error(std::string("cannot start the HDF5 reader (fork: ") + std::strerror(errno) + ")");
  }
  if (pid == 0) {  // the child: read, send, and leave without running the parent's exit handlers
    // A fault in the library kills the child by its signal (not a sanitizer's report): the parent tells
    // it from the child's own failures, which exit with a code (a sanitizer's error, for instance).
    for (const int sig : {SIGSEGV, SIGBUS, SIGFPE, SIGILL}) std::signal(sig, SIG_DFL);
    ::close(fds[0]);
    FdWriter w(fds[1]);
    send(w, read());
    ::close(fds[1]);
    ::_exit(0);
  }
  ::close(fds[1]);
  FdReader r(fds[0]);
  StatusOr<StatismoContent> got = receive(r);
  ::close(fds[0]);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (WIFSIGNALED(status)) {
    return invalid_data(std::string("the HDF5 library crashed reading this file (") + strsignal(WTERMSIG(status)) +
                        "): it is corrupt");
  }
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    return internal_error("the HDF5 reader process failed (exit " + std::to_string(WEXITSTATUS(status)) + ")");
  }
  return got;
}

}  // namespace

StatusOr<StatismoContent> read_statismo_content(const std::string& path) {
  return isolated([&] { return read_content_from_path(path); });
}

StatusOr<StatismoContent> statismo_content_from_bytes(std::span<const std::uint8_t> bytes, const std::string& name) {
  (void)name;
  return isolated([&] { return read_content_from_bytes(bytes); });
}

StatusOr<model::MorphableModel> read_statismo(const std::string& path, const StatismoOptions& options) {
  auto content = read_statismo_content(path);
  if (!content.ok()) return content.status().with_context(file_name(path));
  auto m = model_from_statismo(*content, options);
  if (!m.ok()) return m.status().with_context(file_name(path));
  return m;
}

StatusOr<model::MorphableModel> statismo_from_bytes(std::span<const std::uint8_t> bytes, const std::string& name,
                                                    const StatismoOptions& options) {
  auto content = statismo_content_from_bytes(bytes, name);
  if (!content.ok()) return content.status().with_context(name);
  auto m = model_from_statismo(*content, options);
  if (!m.ok()) return m.status().with_context(name);
  return m;
}

StatusOr<std::vector<std::uint8_t>> statismo_to_bytes(const model::MorphableModel& model) {
  const Status valid = model.check();
  if (!valid.ok()) return invalid_argument("invalid model: " + valid.message());
  const std::lock_guard<std::mutex> lock(hdf5_mutex());
  const QuietErrors quiet;
  return write_image(model);
}

Status write_statismo(const std::string& path, const model::MorphableModel& model) {
  auto bytes = statismo_to_bytes(model);
  if (!bytes.ok()) return bytes.status().with_context(file_name(path));
  return write_file_atomic(path, std::span<const std::uint8_t>(bytes->data(), bytes->size()));
}

}  // namespace rmorph::io
