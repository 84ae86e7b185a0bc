// Benchmark of `rmorph synth`: one scan of 20,000 vertices (20 % missing, default noise and pose), from
// the face draw to the encoded bytes of its four files (disk writes excluded). Issue 3 asks for 200 such
// scans in under 60 s: the median per scan × 200. Run: build/<dir>/tools/bench/rmorph_bench_synth
// --benchmark_repetitions=15 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include "rmorph/synth/dataset.hpp"

namespace {

using namespace rmorph;

void BM_Scan20k(benchmark::State& state) {
  static const synth::FaceClass fc = *synth::procedural_face_class();
  synth::ScanOptions o;
  o.min_vertices = o.max_vertices = 20000;
  std::uint64_t i = 0;
  for (auto _ : state) {
    auto scan = synth::make_scan(fc, o, synth::scan_seed(1, i++));
    benchmark::DoNotOptimize(synth::encode_scan(*scan, 0, "mm"));
  }
}
BENCHMARK(BM_Scan20k)->Unit(benchmark::kMillisecond)->Iterations(14);

}  // namespace

BENCHMARK_MAIN();
