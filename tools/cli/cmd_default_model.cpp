// rmorph default-model --out MODEL.glb [--example EX.ply] [--examples N] [--iterations N] [--seed S]
//                      [--threads T]:
// the embedded default model of the page, made by the learning pipeline (core/learn, what `rmorph train`
// runs) from generated raw scans (core/synth, what `rmorph synth` writes): scans of the procedural face
// class, each with its own tessellation, pose, holes with artificial boundaries, noise and outlier spikes.
// Scan 0 is the reference: complete, unrotated and noise-free, as a lab's cleaned reference template is;
// its triangles become the model's topology. The other scans lose 20–40 % of their surface. `--example` also writes a
// further scan, not trained on, put into the model's topology by core/fit (fit, closest points: `rmorph
// correspond`'s default), as a PLY with a `uchar valid` vertex property; the page opens both.
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "commands.hpp"
#include "rmorph/fit/correspond.hpp"
#include "rmorph/io/model_file.hpp"
#include "rmorph/io/ply.hpp"
#include "rmorph/learn/learn.hpp"
#include "rmorph/synth/face_class.hpp"
#include "rmorph/synth/scan.hpp"
#include "terminal_progress.hpp"

namespace rmorph::cli {

namespace {

struct DefaultModelArgs {
  std::string out;
  std::string example;
  int examples = 24;
  int iterations = 3;
  std::uint64_t seed = 1;
  int threads = 0;
};

/// Options of scan `index` (0: the reference) of the default model's data set; metres, 8,000–10,000
/// vertices.
synth::ScanOptions scan_options(int index) {
  synth::ScanOptions o;
  o.unit_factor = 1.0;
  o.min_vertices = 8000;
  o.max_vertices = 10000;
  if (index == 0) {
    o.missing = 0.0;
    o.rotate_deg = 0.0;
    o.translate_m = 0.0;
    o.scale_jitter = 0.0;
    o.outlier_fraction = 0.0;
    o.noise_mm = 0.0;  // a cleaned template: its noise would stay in the mean wherever it alone has data
  } else {
    o.missing = 0.2 + 0.2 * static_cast<double>((index - 1) % 3) / 2.0;  // 20, 30, 40 %
  }
  return o;
}

int run_default_model(const DefaultModelArgs& a) {
  CancelToken cancel;
  cancel_on_interrupt(&cancel);
  auto fc = synth::procedural_face_class();
  if (!fc.ok()) return fail(fc.status());
  TerminalProgress bar;
  std::vector<mesh::Mesh> scans;
  std::vector<std::string> names;
  for (int i = 0; i < a.examples; ++i) {
    if (is_cancelled(&cancel)) return fail(cancelled("default-model cancelled"));
    bar.report("scans", static_cast<double>(i) / a.examples, "generating scans");
    auto scan = synth::make_scan(*fc, scan_options(i), synth::scan_seed(a.seed, static_cast<std::uint64_t>(i)));
    if (!scan.ok()) return fail(scan.status());
    scans.push_back(std::move(scan->mesh));
    names.push_back("scan " + std::to_string(i));
  }
  learn::LearnOptions lo;
  lo.reference = 0;
  lo.iterations = a.iterations;
  lo.threads = a.threads;
  lo.seed = a.seed;
  auto learnt = learn::learn(std::move(scans), std::move(names), lo, &bar, &cancel);
  if (!learnt.ok()) {
    bar.finish();
    return fail(learnt.status());
  }
  model::MorphableModel& model = learnt->model;
  model.generator = "rmorph default-model (rmorph train on " + std::to_string(a.examples) +
                    " generated scans, seed " + std::to_string(a.seed) + ")";
  mesh::Mesh example;
  if (!a.example.empty()) {
    // A scan none of the model's examples is, in the model's topology; vertices not found carry valid = 0
    // and zero coordinates and colours, never the truth.
    synth::ScanOptions eo = scan_options(1);
    eo.missing = 0.3;
    auto scan = synth::make_scan(*fc, eo, synth::scan_seed(a.seed, static_cast<std::uint64_t>(a.examples)));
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
  const auto& last = learnt->reports.back();
  std::fprintf(stderr,
               "rmorph: wrote %s (%lld vertices, %d of %d scans in the model, %lld shape components, sigma2 %.4g %s^2 "
               "(%s), df %.2f)\n",
               a.out.c_str(), static_cast<long long>(model.num_vertices()), static_cast<int>(last.accepted.size()),
               a.examples, static_cast<long long>(model.shape.components()), model.shape.sigma2, model.unit.c_str(),
               last.sigma2_source.c_str(), last.df_shape);
  return 0;
}

}  // namespace

void add_default_model(CLI::App& app, Commands& commands) {
  auto a = std::make_shared<DefaultModelArgs>();
  CLI::App* sub = app.add_subcommand("default-model",
                                     "Make the embedded default model: rmorph train on generated scans");
  sub->add_option("--out", a->out, "output model (.glb)")->required();
  sub->add_option("--example", a->example, "also write a further scan in the model's topology (.ply, valid property)");
  sub->add_option("--examples", a->examples, "generated scans to train on")
      ->check(CLI::Range(3, 10000))
      ->capture_default_str();
  sub->add_option("--iterations", a->iterations, "iterations of the learning loop at most")
      ->check(CLI::Range(1, 100))->capture_default_str();
  sub->add_option("--seed", a->seed, "seed of the data set and the fits")->capture_default_str();
  sub->add_option("--threads", a->threads, "worker threads (default: all cores)")->check(CLI::Range(0, 1024));
  commands.push_back({sub, [a] { return run_default_model(*a); }});
}

}  // namespace rmorph::cli
