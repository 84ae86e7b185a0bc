// rmorph correspond --model MODEL.glb SCAN --out WARPED.ply [--report R.json] [--method M]
// rmorph correspond --reference REF.ply SCAN --out WARPED.ply ...   (a reference mesh stands in for a model)
// Puts one scan into the model's reference topology (the paper's steps 4–6, core/fit/correspond.hpp):
// the registered example in the model's frame and unit, the rigid part removed, with the `valid` vertex
// property marking the vertices found (DESIGN.md §6). The report gives the alignment, the fit, the flow
// energy per level and the fraction found.
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "commands.hpp"
#include "json_util.hpp"
#include "rmorph/fit/correspond.hpp"
#include "rmorph/io/file.hpp"
#include "rmorph/io/model_file.hpp"
#include "rmorph/io/mesh_io.hpp"
#include "rmorph/io/ply.hpp"
#include "terminal_progress.hpp"

namespace rmorph::cli {

namespace {

struct CorrespondArgs {
  std::string model;
  std::string reference;
  std::string scan;
  std::string out;
  std::string report;
  std::string method = "fit+refine";
};

int run_correspond(const CorrespondArgs& args, const CLI::App& command) {
  if (args.model.empty() == args.reference.empty()) return usage_error(command, "give exactly one of --model and --reference");
  fit::CorrespondOptions options;
  if (!fit::parse_method(args.method, options.method))
    return usage_error(command, "--method must be fit+refine, fit-only, fit+flow, zero-flow, closest-mean or reference-flow");
  model::MorphableModel mm;
  if (!args.model.empty()) {
    auto m = io::read_model(args.model);
    if (!m.ok()) return fail(m.status());
    mm = std::move(*m);
  } else {
    auto ref = io::read_mesh(args.reference);
    if (!ref.ok()) return fail(ref.status());
    auto rm = fit::reference_model(*ref, true, args.reference);  // refuses missing vertices, naming the file
    if (!rm.ok()) return fail(rm.status());
    mm = std::move(rm->model);
    const auto model_fit = options.method;
    if (model_fit == fit::CorrespondMethod::kFitFlow || model_fit == fit::CorrespondMethod::kFitOnly ||
        model_fit == fit::CorrespondMethod::kZeroFlow) {
      return usage_error(command, "--method " + args.method + " needs a model (--model); with --reference use "
                                  "closest-mean, reference-flow or fit+refine (the reference deformed onto the scan)");
    }
  }
  auto scan = io::read_mesh(args.scan);
  if (!scan.ok()) return fail(scan.status());
  CancelToken cancel;
  cancel_on_interrupt(&cancel);
  TerminalProgress bar;
  auto c = fit::correspond(mm, *scan, options, args.scan, &bar, &cancel);
  if (!c.ok()) return fail(c.status());
  bar.finish();
  if (const Status s = io::write_ply(args.out, c->warped); !s.ok()) return fail(s);
  if (!args.report.empty()) {
    nlohmann::json j;
    j["scan"] = args.scan;
    j["model"] = args.model.empty() ? args.reference : args.model;
    j["method"] = fit::method_name(options.method);
    j["vertices"] = c->warped.num_vertices();
    j["found_fraction"] = c->found_fraction;
    j["pose"] = similarity_json(c->pose);  // model → scan: x_scan = scale·R·x_model + t
    if (c->fit.alignment) {
      j["alignment"] = alignment_json(*c->fit.alignment);
    }
    j["fit"] = {{"matched_fraction", c->fit.matched_fraction}, {"observed_rms", c->fit.observed_rms},
                {"iterations", c->fit.steps.size()}, {"warnings", c->fit.warnings}};
    nlohmann::json levels = nlohmann::json::array();
    for (const auto& l : c->flow.levels) {
      levels.push_back({{"level", l.level}, {"width", l.width}, {"height", l.height}, {"energy_before", l.energy_before},
                        {"energy_after", l.energy_after}, {"valid_fraction", l.valid_fraction},
                        {"solved_fraction", l.solved_fraction}});
    }
    j["flow_levels"] = levels;
    j["flow_seconds"] = c->flow_seconds;
    if (options.method == fit::CorrespondMethod::kFitRefine) {
      nlohmann::json steps = nlohmann::json::array();
      for (const auto& st : c->refine) {
        steps.push_back({{"stage", st.stage}, {"iteration", st.iteration}, {"smoothing_mm", st.smoothing_mm},
                         {"gate_mm", st.gate_mm}, {"matched", st.matched}, {"rms_mm", st.rms_mm},
                         {"cg_iterations", st.cg_iterations}});
      }
      j["refine_steps"] = steps;
      j["refine_seconds"] = c->refine_seconds;
    }
    if (const Status st = io::write_file_atomic(args.report, j.dump(2) + "\n"); !st.ok()) return fail(st);
  }
  std::fprintf(stderr, "rmorph: wrote %s (%s, %.0f %% of the reference vertices found)\n", args.out.c_str(),
               fit::method_name(options.method), 100 * c->found_fraction);
  return 0;
}

}  // namespace

void add_correspond(CLI::App& app, Commands& commands) {
  auto args = std::make_shared<CorrespondArgs>();
  CLI::App* sub = app.add_subcommand("correspond", "Register a scan into the model's topology (PLY with valid)");
  sub->add_option("--model", args->model, "model (.glb)");
  sub->add_option("--reference", args->reference, "a reference mesh (any readable format) instead of a model");
  sub->add_option("SCAN", args->scan, "scan (.ply, .obj, .stl, .gltf, .glb)")->required();
  sub->add_option("--out", args->out, "registered example (.ply, model topology, valid = found)")->required();
  sub->add_option("--method", args->method,
                  "fit+refine (default: non-rigid ICP after the fit; with --reference the reference aligned and "
                  "deformed onto the scan), fit-only, fit+flow, zero-flow, closest-mean, reference-flow")
      ->capture_default_str();
  sub->add_option("--report", args->report, "write a JSON report (alignment, fit, flow per level, fraction found)");
  commands.push_back({sub, [args, sub] { return run_correspond(*args, *sub); }});
}

}  // namespace rmorph::cli
