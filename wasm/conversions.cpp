#include "conversions.hpp"

#include <emscripten/wire.h>

#include <limits>
#include <optional>

namespace rmorph::wasm {

using emscripten::val;

std::vector<std::uint8_t> bytes_from_js(const val& array) {
  return emscripten::convertJSArrayToNumberVector<std::uint8_t>(array);
}

namespace {
template <typename T>
val typed_copy(const T* data, std::size_t count) {
  // A view on the wasm heap, sliced so JS owns a copy that survives memory growth.
  return val(emscripten::typed_memory_view(count, data)).call<val>("slice");
}

bool present(const val& v) { return !v.isUndefined() && !v.isNull(); }
}  // namespace

val bytes_to_js(const std::vector<std::uint8_t>& bytes) { return typed_copy(bytes.data(), bytes.size()); }

namespace {

StatusOr<io::StatismoArray> array_from_js(const val& a, const std::string& path) {
  io::StatismoArray out;
  if (!present(a)) return out;
  const val dims = a["dims"];
  const val values = a["values"];
  if (!present(dims) || !present(values)) return invalid_data(path + " needs dims and values");
  const std::vector<double> d = emscripten::convertJSArrayToNumberVector<double>(dims);
  std::uint64_t count = 1;
  for (const double x : d) {
    if (!(x >= 0 && x <= 4e9) || x != static_cast<double>(static_cast<std::uint64_t>(x))) {
      return invalid_data(path + ".dims holds " + std::to_string(x) + ", not a dimension");
    }
    out.dims.push_back(static_cast<std::uint64_t>(x));
    count *= static_cast<std::uint64_t>(x);
    if (count > (std::uint64_t{1} << 31)) return invalid_data(path + ": more than 2^31 values");
  }
  const double length = values["length"].isNumber() ? values["length"].as<double>() : -1.0;
  if (length != static_cast<double>(count)) {
    return invalid_data(path + ".values has " + std::to_string(static_cast<std::int64_t>(length)) +
                        " numbers for " + std::to_string(count) + " dims' values");
  }
  out.values = emscripten::convertJSArrayToNumberVector<float>(values);
  return out;
}

StatusOr<std::optional<io::StatismoGroup>> group_from_js(const val& g, const std::string& name) {
  if (!present(g)) return std::optional<io::StatismoGroup>();
  io::StatismoGroup out;
  RMORPH_ASSIGN_OR_RETURN(out.mean, array_from_js(g["mean"], name + ".mean"));
  RMORPH_ASSIGN_OR_RETURN(out.basis, array_from_js(g["basis"], name + ".basis"));
  RMORPH_ASSIGN_OR_RETURN(out.variance, array_from_js(g["variance"], name + ".variance"));
  RMORPH_ASSIGN_OR_RETURN(out.points, array_from_js(g["points"], name + ".points"));
  RMORPH_ASSIGN_OR_RETURN(io::StatismoArray cells, array_from_js(g["cells"], name + ".cells"));
  out.cell_dims = cells.dims;
  // Indices through float are exact below 2^24 (16.7 million vertices); the conversion checks the range.
  out.cells.assign(cells.values.begin(), cells.values.end());
  const val noise = g["noiseVariance"];
  out.noise_variance = noise.isNumber() ? noise.as<double>() : std::numeric_limits<double>::quiet_NaN();
  if (g["majorVersion"].isNumber()) out.major_version = g["majorVersion"].as<int>();
  if (g["minorVersion"].isNumber()) out.minor_version = g["minorVersion"].as<int>();
  return std::optional<io::StatismoGroup>(std::move(out));
}

}  // namespace

StatusOr<io::StatismoContent> statismo_from_js(const val& content) {
  if (!present(content)) return invalid_data("expected the statismo file's content");
  io::StatismoContent c;
  if (content["majorVersion"].isNumber()) c.major_version = content["majorVersion"].as<int>();
  if (content["minorVersion"].isNumber()) c.minor_version = content["minorVersion"].as<int>();
  RMORPH_ASSIGN_OR_RETURN(c.shape, group_from_js(content["shape"], "shape"));
  RMORPH_ASSIGN_OR_RETURN(c.color, group_from_js(content["color"], "color"));
  RMORPH_ASSIGN_OR_RETURN(c.expression, group_from_js(content["expression"], "expression"));
  if (content["landmarksJson"].isString()) c.landmarks_json = content["landmarksJson"].as<std::string>();
  if (content["landmarksText"].isString()) c.landmarks_text = content["landmarksText"].as<std::string>();
  if (content["fileUnit"].isString()) c.unit = content["fileUnit"].as<std::string>();
  return c;
}

StatusOr<mesh::Mesh> mesh_from_js(const val& data) {
  if (!present(data)) return invalid_argument("expected a mesh object");
  const val positions = data["positions"];
  const val triangles = data["triangles"];
  if (!present(positions) || !present(triangles)) return invalid_argument("a mesh needs positions and triangles");
  const std::vector<float> p = emscripten::convertJSArrayToNumberVector<float>(positions);
  // As doubles, so that negative, fractional or too large indices from a plain JS array are caught.
  const std::vector<double> t = emscripten::convertJSArrayToNumberVector<double>(triangles);
  if (p.size() % 3 != 0) return invalid_argument("positions must have a length divisible by 3");
  if (t.size() % 3 != 0) return invalid_argument("triangles must have a length divisible by 3");
  const auto n = static_cast<Eigen::Index>(p.size() / 3);
  mesh::Mesh m;
  m.positions = Eigen::Map<const Matrix3Xf>(p.data(), 3, n);
  m.triangles.resize(3, static_cast<Eigen::Index>(t.size() / 3));
  for (std::size_t i = 0; i < t.size(); ++i) {
    if (!(t[i] >= 0.0 && t[i] <= INT32_MAX) || t[i] != static_cast<double>(static_cast<std::int64_t>(t[i]))) {
      return invalid_argument("triangle index " + std::to_string(t[i]) + " at position " + std::to_string(i) +
                              " is not a vertex index");
    }
    m.triangles.data()[i] = static_cast<std::int32_t>(t[i]);
  }
  if (present(data["colors"])) {
    const std::vector<float> c = emscripten::convertJSArrayToNumberVector<float>(data["colors"]);
    if (c.size() != p.size()) {
      return invalid_argument("colors has " + std::to_string(c.size()) + " values for " + std::to_string(p.size()) +
                              " coordinates");
    }
    m.colors = Eigen::Map<const Matrix3Xf>(c.data(), 3, n);
  }
  if (present(data["valid"])) {
    const std::vector<std::uint8_t> v = emscripten::convertJSArrayToNumberVector<std::uint8_t>(data["valid"]);
    if (static_cast<Eigen::Index>(v.size()) != n) {
      return invalid_argument("valid has " + std::to_string(v.size()) + " entries for " + std::to_string(n) +
                              " vertices");
    }
    m.valid = Eigen::Map<const MaskX>(v.data(), n);
  }
  return m;
}

val mesh_to_js(const mesh::Mesh& mesh) {
  val out = val::object();
  out.set("positions", typed_copy(mesh.positions.data(), static_cast<std::size_t>(mesh.positions.size())));
  out.set("colors", mesh.has_colors()
                        ? typed_copy(mesh.colors.data(), static_cast<std::size_t>(mesh.colors.size()))
                        : val::null());
  static_assert(sizeof(std::int32_t) == sizeof(std::uint32_t));
  out.set("triangles", typed_copy(reinterpret_cast<const std::uint32_t*>(mesh.triangles.data()),
                                  static_cast<std::size_t>(mesh.triangles.size())));
  out.set("valid", mesh.has_mask() ? typed_copy(mesh.valid.data(), static_cast<std::size_t>(mesh.valid.size()))
                                   : val::null());
  return out;
}

val error_to_js(const Status& status) {
  val out = val::object();
  out.set("error", status.message().empty() ? std::string(status_code_name(status.code())) : status.message());
  return out;
}

}  // namespace rmorph::wasm
