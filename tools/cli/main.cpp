// The rmorph command line (DESIGN.md §6). Exit codes: 0 success, 1 bad input (one line on stderr naming
// the problem), 2 bad arguments (the usage on stderr).
#include <CLI/CLI.hpp>
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>

#include "rmorph/io/model_file.hpp"
#include "rmorph/io/ply.hpp"
#include "rmorph/model/linear_model.hpp"
#include "rmorph/synth/simple_face.hpp"
#include "terminal_progress.hpp"

namespace {

using rmorph::Status;

int fail(const Status& status) {
  std::fprintf(stderr, "rmorph: %s\n", status.message().c_str());
  return 1;
}

/// `rmorph info MODEL.glb [--json]`
int run_info(const std::string& path, bool json) {
  auto model = rmorph::io::read_model(path);
  if (!model.ok()) return fail(model.status());
  const auto& m = *model;
  const double df_s = rmorph::model::degrees_of_freedom(m.shape, m.shape.sigma2);
  const double df_t = rmorph::model::degrees_of_freedom(m.texture, m.texture.sigma2);
  if (json) {
    nlohmann::json j;
    j["file"] = path;
    j["version"] = rmorph::io::kModelFileVersion;
    j["vertices"] = m.num_vertices();
    j["triangles"] = m.triangles.cols();
    j["examples"] = m.num_examples;
    j["unit"] = m.unit;
    j["generator"] = m.generator;
    j["shape_components"] = m.shape.components();
    j["texture_components"] = m.texture.components();
    j["sigma2_shape"] = m.shape.sigma2;
    j["sigma2_texture"] = m.texture.sigma2;
    j["df_shape"] = df_s;
    j["df_texture"] = df_t;
    j["variance_sum_shape"] = rmorph::model::variance_sum(m.shape);
    j["variance_sum_texture"] = rmorph::model::variance_sum(m.texture);
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::printf("%s\n", path.c_str());
  std::printf("  vertices            %lld\n", static_cast<long long>(m.num_vertices()));
  std::printf("  triangles           %lld\n", static_cast<long long>(m.triangles.cols()));
  std::printf("  examples            %d\n", m.num_examples);
  std::printf("  unit                %s\n", m.unit.c_str());
  std::printf("  generator           %s\n", m.generator.c_str());
  std::printf("  shape components    %lld   sigma2 %.6g %s^2   df %.3f   variance sum %.6g\n",
              static_cast<long long>(m.shape.components()), m.shape.sigma2, m.unit.c_str(), df_s,
              rmorph::model::variance_sum(m.shape));
  std::printf("  texture components  %lld   sigma2 %.6g   df %.3f\n", static_cast<long long>(m.texture.components()),
              m.texture.sigma2, df_t);
  return 0;
}

/// `rmorph default-model --out MODEL.glb [--example EX.ply] [--examples N] [--seed S]`
int run_default_model(const std::string& out, const std::string& example_out,
                      const rmorph::synth::DefaultModelOptions& options) {
  rmorph::CancelToken cancel;
  rmorph::cli::cancel_on_interrupt(&cancel);
  rmorph::cli::TerminalProgress bar;
  auto model = rmorph::synth::make_default_model(options, &bar, &cancel);
  bar.finish();
  if (!model.ok()) return fail(model.status());
  if (const Status s = rmorph::io::write_model(out, *model); !s.ok()) return fail(s);
  if (!example_out.empty()) {
    // A face none of the model's examples is (its seed follows the held-out ones), with the page's
    // demonstration hole: missing vertices carry valid = 0 and zero coordinates, never the truth.
    rmorph::mesh::Mesh face = rmorph::synth::random_simple_face(
        options.seed + static_cast<std::uint64_t>(options.examples + options.heldout), options.face);
    face.valid = rmorph::synth::demo_hole_mask(face);
    for (Eigen::Index i = 0; i < face.num_vertices(); ++i) {
      if (face.valid[i] == 0) {
        face.positions.col(i).setZero();
        face.colors.col(i).setZero();
      }
    }
    if (const Status s = rmorph::io::write_ply(example_out, face); !s.ok()) return fail(s);
  }
  std::fprintf(stderr, "rmorph: wrote %s (%lld vertices, %lld shape components, sigma2 %.4g m^2)\n", out.c_str(),
               static_cast<long long>(model->num_vertices()), static_cast<long long>(model->shape.components()),
               model->shape.sigma2);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"rmorph: regularized 3D morphable models (Basso, Vetter, Blanz)"};
  app.require_subcommand(1);

  std::string info_path;
  bool info_json = false;
  CLI::App* info = app.add_subcommand("info", "Print a model's size and statistics");
  info->add_option("MODEL", info_path, "model file (.glb)")->required();
  info->add_flag("--json", info_json, "machine-readable output");

  std::string dm_out, dm_example;
  rmorph::synth::DefaultModelOptions dm;
  CLI::App* dmodel = app.add_subcommand("default-model", "Make the embedded default model from generated faces");
  dmodel->add_option("--out", dm_out, "output model (.glb)")->required();
  dmodel->add_option("--example", dm_example, "also write a held-out partial face (.ply with a valid property)");
  dmodel->add_option("--examples", dm.examples, "training faces")->check(CLI::Range(2, 10000))->capture_default_str();
  dmodel->add_option("--heldout", dm.heldout, "held-out faces for the sigma2 estimate (eq. 9)")
      ->check(CLI::Range(0, 10000))->capture_default_str();
  dmodel->add_option("--seed", dm.seed, "seed of the first face")->capture_default_str();

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << "rmorph: " << e.what() << "\n\n";
    const CLI::App* failing = app.get_subcommands().empty() ? &app : app.get_subcommands().front();
    std::cerr << failing->help();
    return 2;
  }
  if (info->parsed()) return run_info(info_path, info_json);
  if (dmodel->parsed()) return run_default_model(dm_out, dm_example, dm);
  return 2;
}
