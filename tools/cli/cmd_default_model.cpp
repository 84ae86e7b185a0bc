// rmorph default-model --out MODEL.glb [--example EX.ply] [--examples N] [--heldout N] [--seed S]:
// the embedded default model of the page, from simple generated faces (core/synth/simple_face.hpp).
#include <cstdio>
#include <memory>
#include <string>

#include "commands.hpp"
#include "rmorph/io/model_file.hpp"
#include "rmorph/io/ply.hpp"
#include "rmorph/synth/simple_face.hpp"
#include "terminal_progress.hpp"

namespace rmorph::cli {

namespace {

int run_default_model(const std::string& out, const std::string& example_out,
                      const synth::DefaultModelOptions& options) {
  CancelToken cancel;
  cancel_on_interrupt(&cancel);
  TerminalProgress bar;
  auto model = synth::make_default_model(options, &bar, &cancel);
  bar.finish();
  if (!model.ok()) return fail(model.status());
  if (const Status s = io::write_model(out, *model); !s.ok()) return fail(s);
  if (!example_out.empty()) {
    // A face none of the model's examples is (its seed follows the held-out ones), with the page's
    // demonstration hole: missing vertices carry valid = 0 and zero coordinates, never the truth.
    mesh::Mesh face = synth::random_simple_face(
        options.seed + static_cast<std::uint64_t>(options.examples + options.heldout), options.face);
    face.valid = synth::demo_hole_mask(face);
    for (Eigen::Index i = 0; i < face.num_vertices(); ++i) {
      if (face.valid[i] == 0) {
        face.positions.col(i).setZero();
        face.colors.col(i).setZero();
      }
    }
    if (const Status s = io::write_ply(example_out, face); !s.ok()) return fail(s);
  }
  std::fprintf(stderr, "rmorph: wrote %s (%lld vertices, %lld shape components, sigma2 %.4g m^2)\n", out.c_str(),
               static_cast<long long>(model->num_vertices()), static_cast<long long>(model->shape.components()),
               model->shape.sigma2);
  return 0;
}

}  // namespace

void add_default_model(CLI::App& app, Commands& commands) {
  auto out = std::make_shared<std::string>();
  auto example = std::make_shared<std::string>();
  auto options = std::make_shared<synth::DefaultModelOptions>();
  CLI::App* sub = app.add_subcommand("default-model", "Make the embedded default model from generated faces");
  sub->add_option("--out", *out, "output model (.glb)")->required();
  sub->add_option("--example", *example, "also write a held-out partial face (.ply with a valid property)");
  sub->add_option("--examples", options->examples, "training faces")->check(CLI::Range(2, 10000))->capture_default_str();
  sub->add_option("--heldout", options->heldout, "held-out faces for the sigma2 estimate (eq. 9)")
      ->check(CLI::Range(0, 10000))->capture_default_str();
  sub->add_option("--seed", options->seed, "seed of the first face")->capture_default_str();
  commands.push_back({sub, [out, example, options] { return run_default_model(*out, *example, *options); }});
}

}  // namespace rmorph::cli
