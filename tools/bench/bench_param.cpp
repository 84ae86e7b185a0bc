// Benchmark of the cylindrical rasterisation of the paper's sec. 2.1 (core/src/param/cylinder.cpp): a
// 50,000-vertex synthetic scan drawn at 256² and 512² (image, mask and the ψ⁻¹ records), against the
// baseline of a plain vertex splat (project every vertex, keep the largest r in its nearest pixel) run in
// the same process, and ψ⁻¹ at 100,000 sub-pixel positions.
// Run: rmorph_bench_param --benchmark_repetitions=9 --benchmark_report_aggregates_only=true and compare
// the medians within one run.
#include <benchmark/benchmark.h>

#include <cmath>
#include <limits>
#include <memory>

#include "rmorph/param/cylinder.hpp"
#include "rmorph/synth/face_class.hpp"
#include "rmorph/synth/scan.hpp"

namespace {

using namespace rmorph;

struct Data {
  synth::FaceClass fc;
  mesh::Mesh scan;  // in the face frame (metres)
  Data() {
    fc = *synth::procedural_face_class();
    synth::ScanOptions o;
    o.min_vertices = o.max_vertices = 52500;  // about 50,000 after holes (the counter reports it)
    o.missing = 0.2;
    const synth::Scan s = *synth::make_scan(fc, o, 1);
    scan = s.mesh;
    for (Eigen::Index i = 0; i < scan.num_vertices(); ++i) {
      const Vector3d x = scan.positions.col(i).cast<double>() / s.unit_factor;
      scan.positions.col(i) = (s.rotation.transpose() * (x - s.translation) / s.scale).cast<float>();
    }
  }
};

const Data& data() {
  static const Data d;
  return d;
}

param::CylinderFrame frame(int size) {
  param::FrameOptions o;
  o.width = o.height = size;
  o.axis = Eigen::Vector2d(0.0, data().fc.axis_z);
  return *param::frame_from_mesh(data().fc.reference, o);
}

void BM_Rasterize(benchmark::State& state) {
  const param::CylinderFrame f = frame(static_cast<int>(state.range(0)));
  for (auto _ : state) benchmark::DoNotOptimize(param::rasterize(data().scan, f));
  state.counters["vertices"] = static_cast<double>(data().scan.num_vertices());
}
BENCHMARK(BM_Rasterize)->Arg(256)->Arg(512)->Unit(benchmark::kMillisecond);

void BM_VertexSplatBaseline(benchmark::State& state) {
  const param::CylinderFrame f = frame(static_cast<int>(state.range(0)));
  const mesh::Mesh& m = data().scan;
  for (auto _ : state) {
    param::Image im = param::Image::zeros(f.width, f.height, 4);
    std::vector<float> depth(im.pixels(), -std::numeric_limits<float>::infinity());
    for (Eigen::Index i = 0; i < m.num_vertices(); ++i) {
      const param::CylCoord c = f.to_cylinder(m.positions.col(i).cast<double>());
      const Eigen::Vector2d xy = f.to_image(c.phi, c.h);
      const long x = std::lround(xy.x()), y = std::lround(xy.y());
      if (x < 0 || y < 0 || x >= f.width || y >= f.height) continue;
      const std::size_t p = static_cast<std::size_t>(y) * static_cast<std::size_t>(f.width) + static_cast<std::size_t>(x);
      if (c.r <= depth[p]) continue;
      depth[p] = static_cast<float>(c.r);
      im.mask[p] = 1;
      im.data[p] = static_cast<float>(c.r);
      for (int k = 0; k < 3; ++k) im.data[static_cast<std::size_t>(k + 1) * im.pixels() + p] = m.colors(k, i);
    }
    benchmark::DoNotOptimize(im);
  }
}
BENCHMARK(BM_VertexSplatBaseline)->Arg(256)->Arg(512)->Unit(benchmark::kMillisecond);

void BM_Inverse(benchmark::State& state) {
  const param::CylinderFrame f = frame(static_cast<int>(state.range(0)));
  const auto pz = *param::Parameterization::build(data().scan, f);
  std::uint64_t s = 1;
  auto next = [&] {  // a small LCG: positions independent of the platform's <random>
    s = s * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<double>(s >> 11) * (1.0 / 9007199254740992.0);
  };
  std::vector<Eigen::Vector2d> q(100000);
  for (auto& p : q) p = Eigen::Vector2d(next() * f.width - 0.5, next() * f.height - 0.5);
  int found = 0;
  for (auto _ : state) {
    found = 0;
    for (const auto& p : q) found += pz.inverse(p).has_value();
    benchmark::DoNotOptimize(found);
  }
  state.counters["found"] = found;
}
BENCHMARK(BM_Inverse)->Arg(256)->Arg(512)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
