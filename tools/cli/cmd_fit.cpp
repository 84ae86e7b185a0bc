// rmorph fit --model MODEL.glb SCAN --out FIT.glb [--sigma2 auto|X] [--complete] [--unit auto|m|cm|mm|in]
//            [--report R.json]
// Fits the model to one scan (the paper's sec. 4 step 4: MAP by stochastic Newton descent, core/fit) and
// writes, in the scan's own frame (glTF in metres, DESIGN.md §6):
//   default     the regularized reconstruction of the scan at σ² (eq. 8 on the matched vertices);
//   --complete  the completion: the scan's data where it exists, that reconstruction elsewhere, blended
//               (as the page does, so that the same scan at the same σ² completes the same way).
// The report gives coefficients, pose, energies per iteration, residuals, provenance, uncertainty and timings.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "commands.hpp"
#include "json_util.hpp"
#include "rmorph/fit/completion.hpp"
#include "rmorph/fit/fit.hpp"
#include "rmorph/io/file.hpp"
#include "rmorph/io/model_file.hpp"
#include "rmorph/io/mesh_io.hpp"
#include "rmorph/io/ply.hpp"
#include "rmorph/model/morphable_model.hpp"
#include "terminal_progress.hpp"

namespace rmorph::cli {

namespace {

struct FitArgs {
  std::string model;
  std::string scan;
  std::string out;
  std::string sigma2 = "auto";
  std::string unit = "auto";
  bool complete = false;
  std::string report;
  int iterations = fit::FitOptions{}.iterations;
};

std::string check_sigma2(const std::string& s) {
  if (s == "auto") return {};
  try {
    std::size_t used = 0;
    const double v = std::stod(s, &used);
    if (used == s.size() && std::isfinite(v) && v >= 0.0) return {};
  } catch (...) {
  }
  return "expected auto or a number >= 0, got " + s;
}

/// Metres per scan unit: given, or the known unit nearest (in log scale) to what the fitted scale says.
double scan_meters_per_unit(const std::string& unit, const model::MorphableModel& m, const fit::Pose& pose) {
  if (unit == "m") return 1.0;
  if (unit == "cm") return 0.01;
  if (unit == "mm") return 0.001;
  if (unit == "in") return 0.0254;
  return fit::nearest_scan_meters_per_unit(m.unit, pose);
}

std::vector<double> to_vector(const VectorXd& v) { return {v.data(), v.data() + v.size()}; }

int run_fit(const FitArgs& args) {
  using Clock = std::chrono::steady_clock;
  const auto seconds = [](Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); };
  CancelToken cancel;
  cancel_on_interrupt(&cancel);
  const auto t0 = Clock::now();
  auto model = io::read_model(args.model);
  if (!model.ok()) return fail(model.status());
  auto scan = io::read_mesh(args.scan);
  if (!scan.ok()) return fail(scan.status());
  const auto t1 = Clock::now();

  fit::FitOptions options;
  options.iterations = args.iterations;
  fit::FitResult result;
  {
    TerminalProgress bar;
    auto r = fit::fit(*model, *scan, options, args.scan, &bar, &cancel);
    if (!r.ok()) return fail(r.status());
    result = std::move(*r);
    bar.finish();
  }
  const auto t2 = Clock::now();

  const double sigma2 = args.sigma2 == "auto" ? model->shape.sigma2 : std::stod(args.sigma2);
  auto rec = model::Reconstructor::create(*model, result.warped);
  if (!rec.ok()) return fail(rec.status().with_context(args.scan));
  mesh::Mesh output;
  VectorXf geodesic;
  MaskX provenance = result.warped.valid;
  if (args.complete) {
    // The page's completion (wasm/model_handle.cpp): the scan's data blended into the eq. 8
    // reconstruction at σ², so that both give the same completion and it follows σ² in both.
    auto done = fit::complete(result.warped, rec->at(sigma2, model->texture.sigma2));
    if (!done.ok()) return fail(done.status().with_context(args.scan));
    output = std::move(done->mesh);
    provenance = done->observed;
  } else {
    output = rec->at(sigma2, model->texture.sigma2);
  }
  const VectorXd variance = rec->vertex_variance(sigma2);
  const auto t3 = Clock::now();

  const double mpu = scan_meters_per_unit(args.unit, *model, result.pose);
  const mesh::Mesh in_scan = fit::to_scan_frame(output, result.pose);
  if (const Status s = io::write_mesh_glb(args.out, in_scan, mpu); !s.ok()) return fail(s);

  if (!args.report.empty()) {
    nlohmann::json j;
    j["model"] = args.model;
    j["scan"] = args.scan;
    j["output"] = args.complete ? "completion" : "reconstruction";
    j["scan_vertices"] = scan->num_vertices();
    j["model_vertices"] = model->num_vertices();
    j["scan_meters_per_unit"] = mpu;  // the unit label written (given, or the known unit nearest the scale found)
    j["scale_found_meters_per_unit"] = io::meters_per_unit(model->unit) / result.pose.scale;
    j["sigma2_shape"] = sigma2;
    j["df_shape"] = model::degrees_of_freedom(model->shape, sigma2);
    j["alpha"] = to_vector(result.alpha);
    if (model->has_expression()) j["gamma"] = to_vector(result.gamma);  // expression coefficients
    j["beta"] = to_vector(result.beta);
    j["alpha_reconstruction"] = to_vector(rec->shape_coefficients(sigma2));
    j["pose"] = similarity_json(result.pose);  // model → scan: x_scan = scale·R·x_model + t (scan units)
    j["initial_pose"] = similarity_json(result.initial_pose);
    if (result.alignment) j["alignment"] = alignment_json(*result.alignment);
    j["warnings"] = result.warnings;
    j["scan_inside_out"] = result.scan_inside_out;  // its triangles wind clockwise from outside; normals taken reversed
    j["matched_fraction"] = result.matched_fraction;
    j["observed_rms"] = result.observed_rms;  // approximation → scan over matched vertices, scan units
    j["reconstruction_observed_rms"] = rec->observed_rms(sigma2);  // model unit
    j["observed_vertices"] = provenance.cast<int>().sum();
    j["completed_vertices"] = provenance.size() - provenance.cast<int>().sum();
    double mean_sd = 0.0, max_sd = 0.0;
    for (Eigen::Index i = 0; i < variance.size(); ++i) {
      mean_sd += std::sqrt(std::max(0.0, variance[i]));
      max_sd = std::max(max_sd, std::sqrt(std::max(0.0, variance[i])));
    }
    j["predictive_sd_mean"] = variance.size() ? mean_sd / static_cast<double>(variance.size()) : 0.0;  // model unit
    j["predictive_sd_max"] = max_sd;
    nlohmann::json steps = nlohmann::json::array();
    for (const auto& s : result.steps) {
      steps.push_back({{"iteration", s.iteration}, {"components", s.components}, {"samples", s.samples},
                       {"matched", s.matched}, {"rms", s.rms}, {"robust_scale", s.robust_scale}, {"gate", s.gate},
                       {"sigma2_data", s.sigma2_data}, {"energy_data", s.energy_data},
                       {"energy_prior", s.energy_prior}, {"step_norm", s.step_norm}});
    }
    j["steps"] = steps;
    j["seconds"] = {{"read", seconds(t0, t1)}, {"fit", seconds(t1, t2)}, {"reconstruct", seconds(t2, t3)}};
    if (const Status st = io::write_file_atomic(args.report, j.dump(2) + "\n"); !st.ok()) return fail(st);
  }
  for (const std::string& w : result.warnings) std::fprintf(stderr, "rmorph: warning: %s: %s\n", args.scan.c_str(), w.c_str());
  // The scale found: model metres per scan unit from the fitted pose, whatever the unit label.
  const double found_mm = 1000.0 * io::meters_per_unit(model->unit) / result.pose.scale;
  std::fprintf(stderr, "rmorph: wrote %s (%s; %.0f %% of the model matched, RMS %.3g scan units, scale %.4g mm per "
               "scan unit (%s), fit %.2f s)\n",
               args.out.c_str(), args.complete ? "completion" : "reconstruction", 100 * result.matched_fraction,
               result.observed_rms, found_mm, result.alignment ? result.alignment->scale_source.c_str() : "given pose",
               seconds(t1, t2));
  return 0;
}

}  // namespace

void add_fit(CLI::App& app, Commands& commands) {
  auto args = std::make_shared<FitArgs>();
  CLI::App* sub = app.add_subcommand("fit", "Fit a model to a scan; write its reconstruction or completion");
  sub->add_option("--model", args->model, "model (.glb)")->required();
  sub->add_option("SCAN", args->scan, "scan (.ply, .obj, .stl, .gltf, .glb)")->required();
  sub->add_option("--out", args->out, "output mesh (.glb, in the scan's frame)")->required();
  sub->add_option("--sigma2", args->sigma2, "shape sigma2 of the reconstruction: auto (the model's) or a number")
      ->check(check_sigma2)->capture_default_str();
  sub->add_flag("--complete", args->complete, "write the completion (scan data + approximation, blended)");
  sub->add_option("--unit", args->unit, "the scan's unit (auto: from the fitted scale)")
      ->check(CLI::IsMember({"auto", "m", "cm", "mm", "in"}))->capture_default_str();
  sub->add_option("--iterations", args->iterations, "Gauss-Newton iterations")->check(CLI::Range(1, 10000))
      ->capture_default_str();
  sub->add_option("--report", args->report, "write a JSON report (coefficients, pose, energies, timings)");
  commands.push_back({sub, [args] { return run_fit(*args); }});
}

}  // namespace rmorph::cli
