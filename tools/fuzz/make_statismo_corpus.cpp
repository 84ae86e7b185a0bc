// Writes the broken statismo files of tests/data/statismo (bad_*.h5): the reader's broken-file corpus
// (tests/io/test_statismo.cpp checks each gives one clean message) and seeds for the statismo fuzzer,
// with good.h5, a valid 48-vertex model to mutate from. Run once by hand when the corpus changes:
//   g++ -std=c++20 -I/usr/include/hdf5/serial tools/fuzz/make_statismo_corpus.cpp
//     -L/usr/lib/x86_64-linux-gnu/hdf5/serial -lhdf5 -o /tmp/mk && /tmp/mk tests/data/statismo
#include <hdf5.h>

#include "../../tests/io/hdf5_raw.hpp"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

namespace {

constexpr int kNx = 8, kNy = 6, kN = kNx * kNy, kK = 3;

using rmorph::test::hdf5::put;
using rmorph::test::hdf5::put_string;

struct Model {
  std::vector<float> mean, basis, variance{4.0f, 2.0f, 1.0f}, points;
  std::vector<int> cells;
  float noise = 0.5f;
  int minor = 9;
  std::string landmarks = R"([{"id":"a","coordinates":[1,2,3]}])";
};

Model grid() {
  Model m;
  for (int y = 0; y < kNy; ++y) {
    for (int x = 0; x < kNx; ++x) {
      m.mean.insert(m.mean.end(), {10.0f * x, 10.0f * y, 3.0f * std::sin(0.5f * x)});
    }
  }
  m.points.resize(3 * kN);
  for (int i = 0; i < kN; ++i) {
    for (int c = 0; c < 3; ++c) m.points[c * kN + i] = m.mean[3 * i + c];
  }
  // An orthonormal basis: unit vectors along three coordinates.
  m.basis.assign(3 * kN * kK, 0.0f);
  for (int j = 0; j < kK; ++j) m.basis[(3 * j + 2) * kK + j] = 1.0f;
  std::vector<int> rows[3];
  for (int y = 0; y + 1 < kNy; ++y) {
    for (int x = 0; x + 1 < kNx; ++x) {
      const int a = y * kNx + x;
      const int tri[2][3] = {{a, a + 1, a + kNx + 1}, {a, a + kNx + 1, a + kNx}};
      for (const auto& t : tri) {
        for (int c = 0; c < 3; ++c) rows[c].push_back(t[c]);
      }
    }
  }
  for (const auto& r : rows) m.cells.insert(m.cells.end(), r.begin(), r.end());
  return m;
}

void write(const std::string& path, const Model& m, const std::function<void(hid_t)>& extra = {}) {
  const hid_t f = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  const int major = 0;
  put(f, "version/majorVersion", H5T_NATIVE_INT, {}, &major);
  put(f, "version/minorVersion", H5T_NATIVE_INT, {}, &m.minor);
  const auto d = static_cast<hsize_t>(m.mean.size());
  const auto k = static_cast<hsize_t>(m.variance.size());
  if (!m.mean.empty()) put(f, "shape/model/mean", H5T_NATIVE_FLOAT, {d}, m.mean.data());
  if (!m.basis.empty()) put(f, "shape/model/pcaBasis", H5T_NATIVE_FLOAT, {m.basis.size() / k, k}, m.basis.data());
  put(f, "shape/model/pcaVariance", H5T_NATIVE_FLOAT, {k}, m.variance.data());
  put(f, "shape/model/noiseVariance", H5T_NATIVE_FLOAT, {}, &m.noise);
  put(f, "shape/representer/points", H5T_NATIVE_FLOAT, {3, static_cast<hsize_t>(m.points.size() / 3)}, m.points.data());
  put(f, "shape/representer/cells", H5T_NATIVE_INT, {3, static_cast<hsize_t>(m.cells.size() / 3)}, m.cells.data());
  if (!m.landmarks.empty()) put_string(f, "metadata/landmarks/json", m.landmarks);
  if (extra) extra(f);
  H5Fclose(f);
}

std::vector<char> slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

void spit(const std::string& path, const std::vector<char>& bytes) {
  std::ofstream(path, std::ios::binary).write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: make_statismo_corpus DIR\n");
    return 2;
  }
  const std::string dir = argv[1];
  const Model good = grid();
  write(dir + "/good.h5", good);
  const std::vector<char> bytes = slurp(dir + "/good.h5");
  spit(dir + "/bad_truncated.h5", std::vector<char>(bytes.begin(), bytes.begin() + static_cast<long>(bytes.size() / 3)));
  {  // bytes overwritten in the middle (object headers and data)
    std::vector<char> b = bytes;
    for (std::size_t i = b.size() / 4; i < b.size() / 4 + 256 && i < b.size(); ++i) b[i] = static_cast<char>(0xA5);
    spit(dir + "/bad_scribbled.h5", b);
  }
  spit(dir + "/bad_not_hdf5.h5", {'p', 'l', 'y', '\n'});
  spit(dir + "/bad_empty.h5", {});
  {
    Model m = good;
    m.mean[7] = std::nanf("");
    write(dir + "/bad_nan_mean.h5", m);
  }
  {
    Model m = good;
    m.cells[5] = 4800;
    write(dir + "/bad_cells_out_of_range.h5", m);
  }
  {
    Model m = good;
    m.variance[1] = -2.0f;
    write(dir + "/bad_negative_variance.h5", m);
  }
  {
    Model m = good;
    m.variance.push_back(0.5f);  // 4 variances, a basis of 3 columns (written as 108 × 4: wrong rows)
    write(dir + "/bad_basis_shape.h5", m);
  }
  {
    Model m = good;
    m.mean.clear();
    write(dir + "/bad_no_mean.h5", m);
  }
  {
    Model m = good;
    m.minor = 9;
    m.landmarks = "[{\"id\":";
    write(dir + "/bad_landmarks_json.h5", m);
  }
  {  // a mean that claims 3·10⁹ values (chunked, nothing stored)
    Model m = good;
    m.mean.clear();
    write(dir + "/bad_huge_dims.h5", m, [](hid_t f) {
      const hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
      const hsize_t chunk = 1024;
      H5Pset_chunk(dcpl, 1, &chunk);
      put(f, "shape/model/mean", H5T_NATIVE_FLOAT, {3000000000ULL}, nullptr, dcpl);
      H5Pclose(dcpl);
    });
  }
  {  // the mean as a string
    Model m = good;
    m.mean.clear();
    write(dir + "/bad_string_mean.h5", m, [](hid_t f) { put_string(f, "shape/model/mean", "0 0 0"); });
  }
  {  // a cycle: shape/model/up is a hard link back to the root
    write(dir + "/bad_cycle_no_basis.h5", [&] { Model m = good; m.basis.clear(); return m; }(), [](hid_t f) {
      H5Lcreate_hard(f, "/", f, "shape/model/up", H5P_DEFAULT, H5P_DEFAULT);
    });
  }
  {
    Model m = good;
    write(dir + "/bad_version.h5", m, [](hid_t f) {
      const int seven = 7;
      H5Ldelete(f, "version/majorVersion", H5P_DEFAULT);
      put(f, "version/majorVersion", H5T_NATIVE_INT, {}, &seven);
    });
  }
  return 0;
}
