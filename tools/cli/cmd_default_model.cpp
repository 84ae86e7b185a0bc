// rmorph default-model --out MODEL.glb [--example EX.ply] [--ict PATH] [--components K] [--heldout N]
//                      [--seed S]
// rmorph default-model --pack-ict ICT.bin --out PACKED.bin [--modes N]
//
// The embedded default model of the page: the ICT-FaceKit identity model (a PCA of light-stage scans of
// real people, Li et al. 2020, MIT licence), face part, its first K principal components as the shape
// model (synth::ict_face_class rotates ICT's modes to the face part's principal axes: C = UW, orthogonal,
// norm wᵢ, so α ~ N(0, I) as in eq. 5), with σ²
// estimated on held-out examples by eq. 9 (missing data: the eq. 8 reconstructions). The held-out examples
// are drawn from every mode the packed file has (the components beyond K are what this model cannot
// represent), put through what a correspondence step gives: noise along the normal and 20–50 % of the face
// missing in holes and cuts. So σ² is the variance per coordinate of what faces of that population have
// outside the model's span (none at the default K, all the modes), plus the registration noise. ICT has no colour: the texture model is the generator's procedural
// colour (synth::ict_face_class), its σ² estimated the same way.
//
// The source is `tools/default-model/ict_face.bin` (see the README there: what was taken, the licence),
// made from ../shared/data/ict-face by `--pack-ict`. `--example` also writes a generated raw scan of the
// same class, not one of the held-out examples, put into the model's topology by core/fit (fit, closest
// points: `rmorph correspond`'s default), as a PLY with a `uchar valid` vertex property; the page opens both.
#include <algorithm>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "commands.hpp"
#include "rmorph/fit/correspond.hpp"
#include "rmorph/io/file.hpp"
#include "rmorph/io/model_file.hpp"
#include "rmorph/io/ply.hpp"
#include "rmorph/model/morphable_model.hpp"
#include "rmorph/model/ppca.hpp"
#include "rmorph/synth/face_class.hpp"
#include "rmorph/synth/scan.hpp"
#include "terminal_progress.hpp"

#ifndef RMORPH_DEFAULT_ASSET
#define RMORPH_DEFAULT_ASSET "tools/default-model/ict_face.bin"
#endif

namespace rmorph::cli {

namespace {

struct DefaultModelArgs {
  std::string out;
  std::string example;
  std::string ict = RMORPH_DEFAULT_ASSET;
  std::string pack;        ///< --pack-ict: an ICTFACE1 file to pack into `out`
  int modes = 100;         ///< --pack-ict: modes kept
  int components = 100;    ///< K, shape components of the model (default: all 100 the packed file has)
  int heldout = 60;        ///< held-out examples σ² is estimated on
  std::uint64_t seed = 1;
};

/// The linear model of `modes` (3n × k, orthogonal columns) about `mean`, first k columns, in `unit_scale`
/// × the class's unit (metres).
model::LinearModel linear_model(const MatrixXf& modes, const Matrix3Xf& mean, int k, double unit_scale) {
  model::LinearModel m;
  m.mean = model::flatten(mean) * static_cast<float>(unit_scale);
  m.basis = modes.leftCols(k) * static_cast<float>(unit_scale);
  m.w = m.basis.cast<double>().colwise().norm().transpose();
  // Descending wᵢ (LinearModel's invariant); ICT's modes come sorted, the procedural colour's too.
  std::vector<Eigen::Index> order(static_cast<std::size_t>(k));
  for (int i = 0; i < k; ++i) order[static_cast<std::size_t>(i)] = i;
  std::stable_sort(order.begin(), order.end(), [&](Eigen::Index a, Eigen::Index b) { return m.w[a] > m.w[b]; });
  model::LinearModel sorted = m;
  for (int i = 0; i < k; ++i) {
    sorted.basis.col(i) = m.basis.col(order[static_cast<std::size_t>(i)]);
    sorted.w[i] = m.w[order[static_cast<std::size_t>(i)]];
  }
  return sorted;
}

/// Held-out example `index` of the σ² estimate: 20, 30, 40 or 50 % missing, 0.2 mm noise, 0.01 colour noise.
synth::ExampleOptions heldout_options(int index) {
  synth::ExampleOptions o;
  o.missing = 0.2 + 0.1 * static_cast<double>(index % 4);
  return o;
}

int run_pack(const DefaultModelArgs& a) {
  auto bytes = io::read_file(a.pack);
  if (!bytes.ok()) return fail(bytes.status());
  auto packed = synth::pack_ict_face(*bytes, a.pack, a.modes);
  if (!packed.ok()) return fail(packed.status());
  if (const Status s = io::write_file_atomic(a.out, std::string(packed->begin(), packed->end())); !s.ok()) return fail(s);
  std::fprintf(stderr, "rmorph: wrote %s (%zu bytes, %d modes of the face part of %s)\n", a.out.c_str(),
               packed->size(), a.modes, a.pack.c_str());
  return 0;
}

int run_default_model(const DefaultModelArgs& a) {
  if (!a.pack.empty()) return run_pack(a);
  CancelToken cancel;
  cancel_on_interrupt(&cancel);
  auto bytes = io::read_file(a.ict);
  if (!bytes.ok()) return fail(bytes.status());
  auto fc = synth::ict_face_class(*bytes, a.ict);
  if (!fc.ok()) return fail(fc.status());
  if (a.components > fc->shape_components()) {
    return fail(invalid_argument("--components " + std::to_string(a.components) + ": " + a.ict + " has " +
                                 std::to_string(fc->shape_components()) + " modes"));
  }
  TerminalProgress bar;
  // The model is in metres, as every rmorph model the page and the tests have known; σ² in m² (the
  // message below also gives it in mm²).
  constexpr double kUnit = 1.0;
  model::MorphableModel model;
  model.unit = "m";
  model.triangles = fc->reference.triangles;
  model.shape = linear_model(fc->shape_modes, fc->reference.positions, a.components, kUnit);
  model.texture = linear_model(fc->color_modes, fc->reference.colors, fc->color_components(), 1.0);

  // σ² by eq. 9 on held-out registered examples (eq. 8 reconstructions of their observed part).
  std::vector<mesh::Mesh> heldout;
  for (int i = 0; i < a.heldout; ++i) {
    if (is_cancelled(&cancel)) return fail(cancelled("default-model cancelled"));
    bar.report("examples", static_cast<double>(i) / a.heldout, "generating held-out examples");
    auto ex = synth::make_registered_example(*fc, heldout_options(i), synth::scan_seed(a.seed, static_cast<std::uint64_t>(i)));
    if (!ex.ok()) return fail(ex.status());
    ex->positions *= static_cast<float>(kUnit);
    heldout.push_back(std::move(*ex));
  }
  bar.report("sigma2", 0.0, "estimating sigma2 on the held-out examples (eq. 9)");
  for (const bool texture : {false, true}) {
    auto data = model::example_data(heldout, texture);
    if (!data.ok()) return fail(data.status());
    model::LinearModel& lm = texture ? model.texture : model.shape;
    auto s2 = model::estimate_sigma2_heldout(lm, *data);
    if (!s2.ok()) return fail(s2.status().with_context(texture ? "texture sigma2" : "shape sigma2"));
    lm.sigma2 = *s2;
  }
  model.num_examples = a.heldout;
  model.generator = "rmorph default-model (ICT-FaceKit identity model, face, " + std::to_string(a.components) +
                    " of " + std::to_string(fc->shape_components()) + " components; sigma2 by eq. 9 on " +
                    std::to_string(a.heldout) + " held-out examples, seed " + std::to_string(a.seed) + ")";
  if (const Status s = model.check(); !s.ok()) return fail(s);

  mesh::Mesh example;
  if (!a.example.empty()) {
    // A raw scan of the class (its own tessellation, pose, holes, noise), none of the held-out examples,
    // in the model's topology; vertices not found carry valid = 0 and zero coordinates and colours.
    synth::ScanOptions eo;
    eo.missing = 0.3;
    eo.min_vertices = 20000;
    eo.max_vertices = 25000;
    auto scan = synth::make_scan(*fc, eo, synth::scan_seed(a.seed, static_cast<std::uint64_t>(a.heldout)));
    if (!scan.ok()) return fail(scan.status());
    auto c = fit::correspond(model, scan->mesh, {}, "the example scan", &bar, &cancel);
    if (!c.ok()) {
      bar.finish();
      return fail(c.status());
    }
    example = std::move(c->warped);
    for (Eigen::Index i = 0; i < example.num_vertices(); ++i) {
      if (example.valid[i] != 0) continue;
      example.positions.col(i).setZero();
      if (example.has_colors()) example.colors.col(i).setZero();
    }
  }
  bar.finish();
  if (const Status s = io::write_model(a.out, model); !s.ok()) return fail(s);
  if (!a.example.empty()) {
    if (const Status s = io::write_ply(a.example, example); !s.ok()) return fail(s);
  }
  std::fprintf(stderr,
               "rmorph: wrote %s (%lld vertices, %lld shape components, sigma2 %.4g mm^2 (eq. 9 on %d held-out "
               "examples), df %.2f; texture sigma2 %.4g)\n",
               a.out.c_str(), static_cast<long long>(model.num_vertices()),
               static_cast<long long>(model.shape.components()), model.shape.sigma2 * 1e6, a.heldout,
               model::degrees_of_freedom(model.shape, model.shape.sigma2), model.texture.sigma2);
  return 0;
}

}  // namespace

void add_default_model(CLI::App& app, Commands& commands) {
  auto a = std::make_shared<DefaultModelArgs>();
  CLI::App* sub = app.add_subcommand("default-model",
                                     "Make the embedded default model from the ICT-FaceKit identity model");
  sub->add_option("--out", a->out, "output model (.glb), or the packed file with --pack-ict")->required();
  sub->add_option("--example", a->example, "also write a generated scan in the model's topology (.ply, valid property)");
  sub->add_option("--ict", a->ict, "the packed ICT face (ICTFACEQ) or the full ICTFACE1 file")->capture_default_str();
  sub->add_option("--components", a->components, "shape components K")->check(CLI::Range(1, 10000))->capture_default_str();
  sub->add_option("--heldout", a->heldout, "held-out examples sigma2 is estimated on")
      ->check(CLI::Range(1, 10000))->capture_default_str();
  sub->add_option("--seed", a->seed, "seed of the held-out examples and the example scan")->capture_default_str();
  sub->add_option("--pack-ict", a->pack, "pack the face part of this ICTFACE1 file into --out (the embedded source)");
  sub->add_option("--modes", a->modes, "modes --pack-ict keeps")->check(CLI::Range(1, 10000))->capture_default_str();
  commands.push_back({sub, [a] { return run_default_model(*a); }});
}

}  // namespace rmorph::cli
