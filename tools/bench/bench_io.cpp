// Reading speed of the mesh readers on a 1M-triangle mesh (a 708×708 grid: 502,681 vertices, 1,002,528
// triangles, coloured), from bytes in memory, as MB/s of file size; the baseline is a memcpy of the same
// bytes in the same process (the ratio is what to compare between machines). Run:
//   build/native-release/tools/bench/rmorph_bench_io --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <cstring>
#include <string>
#include <vector>

#include "rmorph/io/gltf.hpp"
#include "rmorph/io/model_file.hpp"
#include "rmorph/io/obj.hpp"
#include "rmorph/io/ply.hpp"
#include "rmorph/io/stl.hpp"

namespace {

rmorph::mesh::Mesh big_grid() {
  constexpr int k = 708;
  rmorph::mesh::Mesh m;
  const int n = (k + 1) * (k + 1);
  m.positions.resize(3, n);
  m.colors.resize(3, n);
  for (int j = 0; j <= k; ++j) {
    for (int i = 0; i <= k; ++i) {
      const float x = static_cast<float>(i) / k;
      const float y = static_cast<float>(j) / k;
      m.positions.col(j * (k + 1) + i) << 0.2f * x, 0.2f * y, 0.01f * x * y;
      m.colors.col(j * (k + 1) + i) << x, y, 0.5f;
    }
  }
  m.triangles.resize(3, 2 * k * k);
  int t = 0;
  for (int j = 0; j < k; ++j) {
    for (int i = 0; i < k; ++i) {
      const int a = j * (k + 1) + i;
      m.triangles.col(t++) << a, a + 1, a + k + 2;
      m.triangles.col(t++) << a, a + k + 2, a + k + 1;
    }
  }
  return m;
}

const rmorph::mesh::Mesh& mesh() {
  static const rmorph::mesh::Mesh m = big_grid();
  return m;
}

const std::vector<std::uint8_t>& ply_bytes() {
  static const std::vector<std::uint8_t> b = *rmorph::io::write_ply_bytes(mesh());
  return b;
}
const std::vector<std::uint8_t>& glb_bytes() {
  static const std::vector<std::uint8_t> b = *rmorph::io::mesh_to_glb(mesh());
  return b;
}
const std::vector<std::uint8_t>& draco_bytes() {
  static const std::vector<std::uint8_t> b = [] {
    rmorph::io::GlbWriteOptions o;
    o.draco = true;
    return *rmorph::io::mesh_to_glb(mesh(), 1.0, o);
  }();
  return b;
}
const std::vector<std::uint8_t>& obj_bytes() {
  static const std::vector<std::uint8_t> b = [] {
    const std::string s = *rmorph::io::write_obj_text(mesh());
    return std::vector<std::uint8_t>(s.begin(), s.end());
  }();
  return b;
}

void BM_MemcpyBaseline(benchmark::State& state) {
  const auto& src = ply_bytes();
  std::vector<std::uint8_t> dst(src.size());
  for (auto _ : state) {
    std::memcpy(dst.data(), src.data(), src.size());
    benchmark::DoNotOptimize(dst.data());
    benchmark::ClobberMemory();
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations()) * static_cast<std::int64_t>(src.size()));
}

template <typename Read>
void run(benchmark::State& state, const std::vector<std::uint8_t>& bytes, Read read) {
  for (auto _ : state) {
    auto r = read(bytes);
    if (!r.ok()) state.SkipWithError(r.status().message().c_str());
    benchmark::DoNotOptimize(r);
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations()) * static_cast<std::int64_t>(bytes.size()));
  state.counters["file_MB"] = static_cast<double>(bytes.size()) / 1e6;
}

void BM_ReadPlyBinary(benchmark::State& state) {
  run(state, ply_bytes(), [](const auto& b) { return rmorph::io::read_ply_bytes(b, "big.ply"); });
}
void BM_ReadGlb(benchmark::State& state) {
  run(state, glb_bytes(), [](const auto& b) { return rmorph::io::read_gltf_mesh_bytes(b, "big.glb"); });
}
void BM_ReadGlbDraco(benchmark::State& state) {
  run(state, draco_bytes(), [](const auto& b) { return rmorph::io::read_gltf_mesh_bytes(b, "big.glb"); });
}
void BM_ReadObj(benchmark::State& state) {
  run(state, obj_bytes(), [](const auto& b) { return rmorph::io::read_obj_bytes(b, "big.obj"); });
}

}  // namespace

BENCHMARK(BM_MemcpyBaseline)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ReadPlyBinary)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ReadGlb)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ReadGlbDraco)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ReadObj)->Unit(benchmark::kMillisecond);
BENCHMARK_MAIN();
