// Benchmark of the σ² slider path: a new σ² with the factorisation kept (Reconstructor::at, O(k²) + O(nk))
// against the baseline of refactorising for every σ² (model::reconstruct, O(nk²) per call), in the same
// process on the same model. Run: build/native-release/tools/bench/rmorph_bench --benchmark_repetitions=15
// --benchmark_report_aggregates_only=true, and compare the medians.
#include <benchmark/benchmark.h>

#include "rmorph/model/morphable_model.hpp"
#include "rmorph/synth/simple_face.hpp"

namespace {

using namespace rmorph;

struct Fixture {
  model::MorphableModel model;
  mesh::Mesh partial;
  Fixture() {
    synth::SimpleFaceModelOptions o;  // 24 simple faces in true correspondence, 23 components
    model = *synth::make_simple_face_model(o);
    partial = synth::random_simple_face(999, o.face);
    partial.valid = synth::demo_hole_mask(partial);
  }
};

const Fixture& fixture() {
  static const Fixture f;
  return f;
}

void BM_SliderStep_Reconstructor(benchmark::State& state) {
  const Fixture& f = fixture();
  const model::Reconstructor r = *model::Reconstructor::create(f.model, f.partial);
  double s2 = f.model.shape.sigma2;
  for (auto _ : state) {
    benchmark::DoNotOptimize(r.at(s2, f.model.texture.sigma2));
    s2 *= 1.001;
  }
}
BENCHMARK(BM_SliderStep_Reconstructor)->Unit(benchmark::kMicrosecond);

void BM_SliderStep_Refactorise(benchmark::State& state) {  // baseline
  const Fixture& f = fixture();
  double s2 = f.model.shape.sigma2;
  for (auto _ : state) {
    benchmark::DoNotOptimize(model::reconstruct(f.model, f.partial, s2, f.model.texture.sigma2));
    s2 *= 1.001;
  }
}
BENCHMARK(BM_SliderStep_Refactorise)->Unit(benchmark::kMicrosecond);

void BM_BuildSimpleFaceModel(benchmark::State& state) {
  for (auto _ : state) benchmark::DoNotOptimize(synth::make_simple_face_model());
}
BENCHMARK(BM_BuildSimpleFaceModel)->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace

BENCHMARK_MAIN();
