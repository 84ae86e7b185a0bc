// Benchmark of the shape-only refinement (core/fit/refine, issue 18: at most 2 s natively for a 50,000-
// vertex scan and model). A plain timing program: `rmorph_bench_refine [repetitions=3]`.
//
// The model: 50,176 vertices of the procedural class (12 true shape modes), learnt from 8 faces, so 7
// components and the scans lie outside its span. The scan: an unseen face, 50,000 vertices, 30 % missing.
// Reported, medians over the repetitions: the refinement's wall time, and as a ratio against a baseline
// run in the same process, the model fit it follows (fit::fit with a prepared model, default options);
// the correspondence error (model frame, against the true face) of fit-only and of fit+refine.
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "rmorph/eval/correspondence.hpp"
#include "rmorph/fit/fit.hpp"
#include "rmorph/fit/refine.hpp"
#include "rmorph/model/linear_model.hpp"
#include "rmorph/synth/face_class.hpp"
#include "rmorph/synth/scan.hpp"
#include "rmorph/synth/simple_face.hpp"
#include "bench_util.hpp"

using namespace rmorph;
using bench::Clock;
using bench::median;
using bench::since;

namespace {
int fail(const Status& s) {
  std::fprintf(stderr, "rmorph_bench_refine: %s\n", s.message().c_str());
  return 1;
}
}  // namespace

int main(int argc, char** argv) {
  const int reps = argc > 1 ? std::max(1, std::atoi(argv[1])) : 3;
  synth::ProceduralClassOptions co;
  co.columns = 224;
  co.rows = 224;  // 50,176 vertices
  const auto fc = synth::procedural_face_class(co);
  if (!fc.ok()) return fail(fc.status());
  synth::Rng rng(5);
  std::vector<mesh::Mesh> faces;
  for (int i = 0; i < 8; ++i) {
    VectorXd a(fc->shape_components()), b(fc->color_components());
    for (auto& x : a) x = rng.gaussian();
    for (auto& x : b) x = rng.gaussian();
    faces.push_back(fc->instance(a, b));
  }
  auto model = model::build_model(faces);
  if (!model.ok()) return fail(model.status());
  model->shape.sigma2 = 4e-8;
  model->texture.sigma2 = 1e-4;
  synth::ScanOptions so;
  so.min_vertices = 50000;
  so.max_vertices = 50000;
  so.missing = 0.3;
  const auto scan = synth::make_scan(*fc, so, 23);
  if (!scan.ok()) return fail(scan.status());
  const auto prepared = fit::PreparedModel::create(*model);
  if (!prepared.ok()) return fail(prepared.status());
  std::printf("model: %lld vertices, %lld shape components; scan: %lld vertices\n",
              static_cast<long long>(model->num_vertices()), static_cast<long long>(model->shape.components()),
              static_cast<long long>(scan->mesh.num_vertices()));

  std::vector<double> fit_s, refine_s, err_fit, err_refine, found_fit, found_refine;
  for (int r = 0; r < reps; ++r) {
    auto t = Clock::now();
    const auto f = fit::fit(*prepared, scan->mesh);
    fit_s.push_back(since(t));
    if (!f.ok()) return fail(f.status());
    const mesh::Mesh scan_m = f->pose.inverse().apply(scan->mesh);  // the scan in the model's frame
    fit::RefineOptions ro;
    ro.scan_inside_out = f->scan_inside_out;
    t = Clock::now();
    mesh::Mesh approx = f->approximation;
    approx.valid = f->warped.valid;  // pulled: the fit's overlap, as fit::correspond does
    const auto rf = fit::refine(approx, scan_m, fit::meters_per_unit(model->unit), ro);
    refine_s.push_back(since(t));
    if (!rf.ok()) return fail(rf.status());
    const auto ef = eval::correspondence_error(f->warped, scan->face.positions);
    const auto er = eval::correspondence_error(rf->warped, scan->face.positions);
    if (!ef.ok() || !er.ok()) return fail(!ef.ok() ? ef.status() : er.status());
    err_fit.push_back(ef->mean * 1e3);
    err_refine.push_back(er->mean * 1e3);
    found_fit.push_back(ef->claimed_fraction);
    found_refine.push_back(er->claimed_fraction);
    if (r == 0) {
      int cg = 0;
      std::printf("per ICP iteration (stiffness mm: matches, RMS mm, CG iterations):");
      for (const auto& st : rf->steps) {
        cg += st.cg_iterations;
        std::printf(" %.3g: %d, %.3f, %d;", st.smoothing_mm, st.matched, st.rms_mm, st.cg_iterations);
      }
      std::printf("\n");
      std::printf("refine: %zu ICP iterations, %d CG iterations in all, final RMS %.3f mm\n", rf->steps.size(), cg,
                  rf->rms_mm);
    }
  }
  const double fm = median(fit_s), rm = median(refine_s);
  std::printf("fit (baseline)   %.3f s\n", fm);
  std::printf("refine           %.3f s   (%.2f x the fit)   medians of %d\n", rm, rm / fm, reps);
  std::printf("correspondence   fit-only %.3f mm (%.0f %% found), fit+refine %.3f mm (%.0f %% found): %.2f x\n",
              median(err_fit), 100 * median(found_fit), median(err_refine), 100 * median(found_refine),
              median(err_refine) / median(err_fit));
  return 0;
}
