// rmorph train SCAN... --out MODEL.glb [--reference SCAN] [--iterations N] [--plain] [--accept LIST]
//              [--reject LIST] [--resume] [--checkpoint PATH] [--report R.json] [--warped DIR] [--truth]
//              [--method M] [--first-method M] [--test SCAN...]
// The paper's learning algorithm (sec. 4, core/learn): correspondence and model learnt together from raw
// scans. After every iteration the whole state is checkpointed atomically (default MODEL.glb.ckpt), so
// Ctrl-C (which stops at the next clean point) or a kill loses at most the iteration in progress, and
// --resume continues. With --truth, every scan's `rmorph synth` sidecars (STEM.truth.bin, STEM.face.ply,
// STEM.truth.json beside STEM.ply) give the correspondence error per example in the report, and the
// baseline it is measured against: closest points from the reference scan in its true pose
// (`baseline_closest_true_pose`).
// --test scans (not trained on) measure generalization: each is put into the final model's topology (fit-only
// correspondence), and the report gives the mean distance of its found vertices to their eq. 8
// reconstruction at the model's σ²; with --truth also that of its true shape (the synth face at the
// reference's points, brought into the model frame by the fitted pose), and the test correspondence error.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "commands.hpp"
#include "rmorph/eval/correspondence.hpp"
#include "rmorph/eval/model_metrics.hpp"
#include "rmorph/io/file.hpp"
#include "rmorph/io/mesh_io.hpp"
#include "rmorph/io/model_file.hpp"
#include "rmorph/io/ply.hpp"
#include "rmorph/learn/checkpoint.hpp"
#include "rmorph/learn/learn.hpp"
#include "rmorph/model/linear_model.hpp"
#include "rmorph/model/morphable_model.hpp"
#include "rmorph/synth/scan.hpp"
#include "terminal_progress.hpp"

namespace rmorph::cli {

namespace {

struct TrainArgs {
  std::vector<std::string> scans;
  std::string out;
  std::string reference;
  int iterations = 3;
  bool plain = false;
  std::string accept;
  std::string reject;
  bool resume = false;
  std::string checkpoint;
  std::string report;
  std::string warped;
  bool truth = false;
  std::string method = "fit+refine";
  std::string first_method = "fit+refine";
  int components = -1;
  int threads = 0;
  double threshold = 1.0;
  std::uint64_t seed = 1;
  std::vector<std::string> test;
};

/// The synth ground truth of one scan: true face (reference topology of the class, metres), its
/// transform to the scan's frame, and per scan vertex the class-reference point it samples.
struct Truth {
  mesh::Mesh face;
  Eigen::Matrix4d transform = Eigen::Matrix4d::Identity();
  synth::ScanTruth points;
  double unit_factor = 1.0;  // scan units per metre
};

std::string stem_of(const std::string& path) {
  const std::filesystem::path p(path);
  return (p.parent_path() / p.stem()).string();
}

StatusOr<Truth> read_truth(const std::string& scan_path) {
  const std::string stem = stem_of(scan_path);
  Truth t;
  RMORPH_ASSIGN_OR_RETURN(const auto bin, io::read_file(stem + ".truth.bin"));
  RMORPH_ASSIGN_OR_RETURN(t.points, synth::parse_truth_binary(bin, stem + ".truth.bin"));
  RMORPH_ASSIGN_OR_RETURN(t.face, io::read_mesh(stem + ".face.ply"));
  RMORPH_ASSIGN_OR_RETURN(const auto js, io::read_file(stem + ".truth.json"));
  try {
    const auto j = nlohmann::json::parse(js.begin(), js.end());
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) t.transform(r, c) = j.at("transform").at(r).at(c).get<double>();
    t.unit_factor = j.at("unit_factor").get<double>();
  } catch (const std::exception& e) {
    return invalid_data(stem + ".truth.json: " + e.what());
  }
  return t;
}

/// Millimetre figures of an error measured in scan units (`unit_factor` scan units per metre).
eval::CorrespondenceError in_mm(eval::CorrespondenceError err, double unit_factor) {
  const double mm = 1000.0 / unit_factor;
  err.mean *= mm;
  err.median *= mm;
  err.p95 *= mm;
  err.max *= mm;
  return err;
}

/// Example `e` (warp of scan j) against the truth: the true position of reference vertex i is the point
/// of face j at the class-reference point the reference scan's vertex i samples, in scan j's frame.
/// Errors in millimetres.
StatusOr<eval::CorrespondenceError> truth_error(const learn::ExampleState& e, const Truth& scan, const Truth& ref) {
  if (ref.points.ref_triangle.size() != static_cast<std::size_t>(e.warped.num_vertices())) {
    return invalid_data("the reference's truth has " + std::to_string(ref.points.ref_triangle.size()) +
                        " vertices, the model " + std::to_string(e.warped.num_vertices()));
  }
  const Matrix3Xf truth =
      synth::true_positions_in_scan(scan.face, scan.transform, ref.points.ref_triangle, ref.points.barycentric);
  RMORPH_ASSIGN_OR_RETURN(const eval::CorrespondenceError err, eval::correspondence_error(e.pose.apply(e.warped), truth));
  return in_mm(err, scan.unit_factor);
}

/// The baseline the loop is measured against (issue 18): closest points from the reference scan in its
/// true pose (synth::closest_in_true_pose, 10 mm gate), against the same truth as truth_error, in mm.
StatusOr<eval::CorrespondenceError> closest_true_pose_error(const mesh::Mesh& scan, const Truth& truth,
                                                            const mesh::Mesh& reference, const Truth& ref) {
  if (ref.points.ref_triangle.size() != static_cast<std::size_t>(reference.num_vertices()))
    return invalid_data("the reference's truth does not match its scan's vertex count");
  RMORPH_ASSIGN_OR_RETURN(const mesh::Mesh warped, synth::closest_in_true_pose(reference, ref.transform, scan,
                                                                               truth.transform, 0.010 * truth.unit_factor));
  const Matrix3Xf true_pts =
      synth::true_positions_in_scan(truth.face, truth.transform, ref.points.ref_triangle, ref.points.barycentric);
  RMORPH_ASSIGN_OR_RETURN(const eval::CorrespondenceError err, eval::correspondence_error(warped, true_pts));
  return in_mm(err, truth.unit_factor);
}

/// The index of the scan that `item` names: the same file (a path in any spelling: relative, absolute,
/// through a link), the path as given, its file name or its stem; -1 when none.
int scan_named(const std::string& item, const std::vector<std::string>& scans) {
  std::error_code ec;
  for (std::size_t i = 0; i < scans.size(); ++i) {
    if (std::filesystem::equivalent(item, scans[i], ec) && !ec) return static_cast<int>(i);
  }
  int found = -1;
  for (std::size_t i = 0; i < scans.size(); ++i) {
    const std::filesystem::path p(scans[i]);
    if (item == scans[i] || item == p.filename().string() || item == p.stem().string()) found = static_cast<int>(i);
  }
  return found;
}

/// Indices of the scans named in a comma-separated LIST: a path (any spelling of one of the scans' files),
/// a file name, a stem, or an index. LIST may also be the path of a text file holding such names, one per
/// line (as the page's review saves it) — unless it is one of the scans itself.
StatusOr<std::vector<int>> parse_list(const std::string& list, const std::vector<std::string>& scans,
                                      const std::string& option) {
  std::vector<int> out;
  if (const int whole = scan_named(list, scans); whole >= 0) return std::vector<int>{whole};
  std::string text = list;
  std::error_code ec;
  if (!list.empty() && std::filesystem::is_regular_file(list, ec)) {
    auto bytes = io::read_file(list);
    if (!bytes.ok()) return bytes.status();
    text.assign(bytes->begin(), bytes->end());
  }
  for (char& c : text) {
    if (c == '\n' || c == '\r') c = ',';
  }
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    while (!item.empty() && (item.back() == ' ' || item.back() == '\t')) item.pop_back();
    while (!item.empty() && (item.front() == ' ' || item.front() == '\t')) item.erase(item.begin());
    if (item.empty()) continue;
    int found = scan_named(item, scans);
    if (found < 0 && !item.empty() && item.find_first_not_of("0123456789") == std::string::npos) {
      found = std::stoi(item);
      if (found >= static_cast<int>(scans.size())) found = -1;
    }
    if (found < 0) return invalid_argument(option + ": " + item + " is not one of the scans");
    out.push_back(found);
  }
  return out;
}

/// The final model with its training examples' names (file names, as --accept reads them) and eq. 8
/// coefficients (α at σ²_shape, β at σ²_texture, on each warp's found vertices): what the page's review
/// shows as caricature and anti-face.
model::MorphableModel with_training(const learn::Learner& l, const std::vector<std::string>& paths) {
  model::MorphableModel m = l.model();
  m.training = {};
  const bool textured = m.has_texture() && m.texture.components() > 0;
  for (std::size_t i = 0; i < l.examples().size(); ++i) {
    const learn::ExampleState& e = l.examples()[i];
    if (!e.accepted || e.warped.num_vertices() != m.num_vertices()) continue;
    const MaskX observed = model::coordinate_mask(e.warped.has_mask() ? e.warped.valid : MaskX::Ones(m.num_vertices()),
                                                  m.num_vertices());  // 3n flags
    auto shape = model::PartialInference::create(m.shape, observed, model::flatten(e.warped.positions));
    if (!shape.ok()) {
      std::fprintf(stderr, "rmorph: %s left out of the model's review data: %s\n", paths[i].c_str(),
                   shape.status().message().c_str());
      continue;
    }
    VectorXd beta;
    if (textured && e.warped.has_colors()) {
      auto tex = model::PartialInference::create(m.texture, observed, model::flatten(e.warped.colors));
      if (!tex.ok()) {
        std::fprintf(stderr, "rmorph: %s left out of the model's review data: %s\n", paths[i].c_str(),
                     tex.status().message().c_str());
        continue;
      }
      beta = tex->coefficients(m.texture.sigma2);
    } else if (textured) {
      beta = VectorXd::Zero(m.texture.components());
    }
    m.training.names.push_back(std::filesystem::path(paths[i]).filename().string());
    m.training.alpha.push_back(shape->coefficients(m.shape.sigma2));
    if (m.has_texture()) m.training.beta.push_back(beta.size() ? beta : VectorXd::Zero(m.texture.components()));
  }
  return m;
}

nlohmann::json number_or_null(double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr); }

nlohmann::json iteration_json(const learn::IterationReport& r, const learn::Learner& l,
                              const std::vector<std::optional<Truth>>& truths) {
  const auto names = [&](const std::vector<int>& v) {
    nlohmann::json a = nlohmann::json::array();
    for (const int i : v) a.push_back(l.names()[static_cast<std::size_t>(i)]);
    return a;
  };
  nlohmann::json j;
  j["iteration"] = r.iteration;
  j["method"] = r.method;
  j["processed"] = names(r.processed);
  j["newly_accepted"] = names(r.newly_accepted);
  j["accepted"] = names(r.accepted);
  j["accepted_count"] = r.accepted.size();
  j["components"] = r.components;
  j["sigma2_shape"] = r.sigma2_shape;
  j["sigma2_texture"] = r.sigma2_texture;
  j["sigma2_source"] = r.sigma2_source;
  j["df_shape"] = r.df_shape;
  j["variance_sum_shape"] = r.variance_sum_shape;
  j["noise_cv"] = number_or_null(r.noise_cv);
  j["df_at_noise_cv"] = number_or_null(r.df_at_noise_cv);
  j["em_iterations"] = r.em_iterations;
  j["final"] = r.final;
  j["seconds"] = {{"correspond", r.seconds_correspond}, {"select", r.seconds_select}, {"build", r.seconds_build},
                  {"sigma2", r.seconds_sigma2}};
  nlohmann::json ex = nlohmann::json::array();
  double sum = 0, sum_acc = 0;
  int count = 0, count_acc = 0;
  const bool have_truth = !truths.empty();
  for (std::size_t i = 0; i < l.examples().size(); ++i) {
    const auto& e = l.examples()[i];
    nlohmann::json x;
    x["scan"] = l.names()[i];
    x["processed"] = e.processed;
    x["accepted"] = e.accepted;
    x["accepted_iteration"] = e.accepted_iteration;
    x["found_fraction"] = e.found_fraction;
    x["score"] = e.score.score;
    x["caricature"] = {{"flipped", e.score.caricature.flipped}, {"edge_rms", e.score.caricature.edge_rms},
                       {"rough_rms", e.score.caricature.rough_rms}, {"spikes", e.score.caricature.spikes}};
    x["antiface"] = {{"flipped", e.score.antiface.flipped}, {"edge_rms", e.score.antiface.edge_rms},
                     {"rough_rms", e.score.antiface.rough_rms}, {"spikes", e.score.antiface.spikes}};
    if (!e.reason.empty()) x["reason"] = e.reason;
    if (have_truth && e.processed && static_cast<int>(i) != l.reference()) {
      const auto err = truth_error(e, *truths[i], *truths[static_cast<std::size_t>(l.reference())]);
      if (err.ok() && err->claimed > 0) {
        x["error_mm"] = {{"mean", err->mean}, {"median", err->median}, {"p95", err->p95}, {"max", err->max},
                         {"claimed_fraction", err->claimed_fraction}};
        sum += err->mean;
        ++count;
        if (e.accepted) {
          sum_acc += err->mean;
          ++count_acc;
        }
      }
    }
    ex.push_back(x);
  }
  j["examples"] = ex;
  if (count > 0) j["mean_error_mm"] = sum / count;  // over every example's current warp (the reference excluded)
  if (count_acc > 0) j["mean_error_accepted_mm"] = sum_acc / count_acc;  // over the training set's
  return j;
}

int run_train(const TrainArgs& a, const CLI::App& command) {
  learn::LearnOptions o;
  o.iterations = a.iterations;
  o.plain = a.plain;
  o.components = a.components;
  o.threads = a.threads;
  o.seed = a.seed;
  o.selection.threshold = a.threshold;
  if (!fit::parse_method(a.method, o.method) ||
      (o.method != fit::CorrespondMethod::kFitOnly && o.method != fit::CorrespondMethod::kFitFlow &&
       o.method != fit::CorrespondMethod::kFitRefine))
    return usage_error(command, "--method must be fit-only, fit+flow or fit+refine");
  if (!fit::parse_method(a.first_method, o.first_method) ||
      (o.first_method != fit::CorrespondMethod::kClosestMean && o.first_method != fit::CorrespondMethod::kReferenceFlow &&
       o.first_method != fit::CorrespondMethod::kFitRefine))
    return usage_error(command, "--first-method must be closest-mean, reference-flow or fit+refine");
  if (a.iterations < 1) return usage_error(command, "--iterations must be at least 1");
  if (a.components == 0 || a.components < -1) return usage_error(command, "--components must be >= 1");
  if (!(a.threshold > 0)) return usage_error(command, "--threshold must be > 0");
  if (!a.reference.empty()) {
    auto r = parse_list(a.reference, a.scans, "--reference");
    if (!r.ok() || r->size() != 1) return usage_error(command, "--reference must name one of the scans");
    o.reference = r->front();
  }
  auto acc = parse_list(a.accept, a.scans, "--accept");
  if (!acc.ok()) return usage_error(command, acc.status().message());
  auto rej = parse_list(a.reject, a.scans, "--reject");
  if (!rej.ok()) return usage_error(command, rej.status().message());
  o.accept = *acc;
  o.reject = *rej;
  const std::string ckpt = a.checkpoint.empty() ? a.out + ".ckpt" : a.checkpoint;

  CancelToken cancel;
  cancel_on_interrupt(&cancel);
  TerminalProgress bar;
  std::vector<mesh::Mesh> scans;
  for (std::size_t i = 0; i < a.scans.size(); ++i) {
    report_progress(&bar, "reading", static_cast<double>(i) / static_cast<double>(a.scans.size()), a.scans[i]);
    auto m = io::read_mesh(a.scans[i]);
    if (!m.ok()) {
      bar.finish();
      return fail(m.status());
    }
    scans.push_back(std::move(*m));
  }
  std::vector<std::optional<Truth>> truths;
  if (a.truth) {
    for (const auto& s : a.scans) {
      auto t = read_truth(s);
      if (!t.ok()) {
        bar.finish();
        return fail(t.status());
      }
      truths.emplace_back(std::move(*t));
    }
  }
  std::optional<learn::Learner> learner;
  if (a.resume) {
    auto l = learn::load_checkpoint(ckpt, std::move(scans), a.scans, o);
    if (!l.ok()) {
      bar.finish();
      return fail(l.status());
    }
    learner.emplace(std::move(*l));
    bar.finish();
    std::fprintf(stderr, "rmorph: resuming %s after iteration %d\n", ckpt.c_str(), learner->iteration());
  } else {
    auto l = learn::Learner::create(std::move(scans), a.scans, o, &bar, &cancel);
    if (!l.ok()) {
      bar.finish();
      return fail(l.status());
    }
    learner.emplace(std::move(*l));
  }
  // Earlier iterations' entries of the report (their warps are gone; keep what was written).
  nlohmann::json iterations = nlohmann::json::array();
  if (a.resume && !a.report.empty() && std::filesystem::exists(a.report)) {
    auto old = io::read_file(a.report);
    if (old.ok()) {
      try {
        for (const auto& it : nlohmann::json::parse(old->begin(), old->end()).at("iterations"))
          if (it.at("iteration").get<int>() <= learner->iteration()) iterations.push_back(it);
      } catch (const std::exception&) {
      }
    }
  }
  nlohmann::json test_json;
  // With --truth: closest points from the reference scan in its true pose, per scan and their mean (for
  // the report only).
  nlohmann::json baseline_json;
  if (a.truth && !a.report.empty()) {
    const std::size_t ref = static_cast<std::size_t>(learner->reference());
    nlohmann::json per = nlohmann::json::array();
    double sum = 0;
    int count = 0;
    for (std::size_t i = 0; i < a.scans.size(); ++i) {
      if (i == ref) continue;
      const auto err = closest_true_pose_error(learner->scans()[i], *truths[i], learner->scans()[ref], *truths[ref]);
      if (!err.ok()) return fail(err.status());
      per.push_back({{"scan", a.scans[i]}, {"mean", err->mean}, {"p95", err->p95}, {"max", err->max},
                     {"claimed_fraction", err->claimed_fraction}});
      sum += err->mean;
      ++count;
    }
    baseline_json["examples"] = per;
    if (count > 0) baseline_json["mean_error_mm"] = sum / count;
  }
  const auto write_report = [&]() -> Status {
    if (a.report.empty()) return ok_status();
    const learn::Learner& l = *learner;
    nlohmann::json j;
    j["scans"] = a.scans;
    j["reference"] = a.scans[static_cast<std::size_t>(l.reference())];
    j["plain"] = a.plain;
    j["method"] = a.method;
    j["iterations"] = iterations;
    j["done"] = l.done();
    j["checkpoint"] = ckpt;
    if (l.done() && !l.reports().empty()) {
      const auto& r = l.reports().back();
      nlohmann::json f;
      f["accepted_count"] = r.accepted.size();
      f["components"] = r.components;
      f["sigma2_shape"] = r.sigma2_shape;
      f["df_shape"] = r.df_shape;
      f["noise_cv"] = number_or_null(r.noise_cv);
      f["df_at_noise_cv"] = number_or_null(r.df_at_noise_cv);
      f["variance_sum_shape"] = r.variance_sum_shape;
      f["unit"] = l.model().unit;
      // Artefacts of the final warps by the selection score against the final mean (caricature, anti-face).
      const mesh::Mesh mean = model::mean_mesh(l.model());
      double score_sum = 0;
      int scored = 0, over = 0;
      for (const auto& e : l.examples()) {
        if (!e.processed) continue;
        const auto s = learn::score_example(e.warped, mean, l.options().selection, 0.001 / fit::meters_per_unit(l.model().unit));
        if (!s.ok()) continue;
        score_sum += s->score;
        ++scored;
        if (!s->acceptable(l.options().selection)) ++over;
      }
      if (scored > 0) {
        f["mean_score_final"] = score_sum / scored;
        f["over_threshold_final"] = over;
      }
      if (iterations.size() > 0 && iterations.back().contains("mean_error_mm"))
        f["mean_error_mm"] = iterations.back()["mean_error_mm"];
      if (iterations.size() > 0 && iterations.back().contains("mean_error_accepted_mm"))
        f["mean_error_accepted_mm"] = iterations.back()["mean_error_accepted_mm"];
      j["final"] = f;
    }
    if (!test_json.is_null()) j["test"] = test_json;
    if (!baseline_json.is_null()) j["baseline_closest_true_pose"] = baseline_json;
    return io::write_file_atomic(a.report, j.dump(2) + "\n");
  };
  while (!learner->done()) {
    auto r = learner->step(&bar, &cancel);
    bar.finish();
    if (!r.ok()) {
      if (r.status().code() == StatusCode::kCancelled) {
        std::fprintf(stderr, "rmorph: interrupted in iteration %d; %s; run again with --resume to continue\n",
                     learner->iteration() + 1,
                     learner->iteration() > 0 ? ("the checkpoint after iteration " + std::to_string(learner->iteration()) +
                                                 " is " + ckpt).c_str()
                                              : "no iteration completed");
        return 1;
      }
      return fail(r.status());
    }
    if (const Status s = learn::save_checkpoint(ckpt, *learner); !s.ok()) return fail(s);
    iterations.push_back(iteration_json(*r, *learner, truths));
    if (const Status s = write_report(); !s.ok()) return fail(s);
    std::fprintf(stderr, "rmorph: iteration %d (%s): %zu of %zu in the training set, %d components, sigma2 %.4g %s^2 (%s), df %.2f\n",
                 r->iteration, r->method.c_str(), r->accepted.size(), learner->scans().size(), r->components,
                 r->sigma2_shape, learner->model().unit.c_str(), r->sigma2_source.c_str(), r->df_shape);
  }
  if (const Status s = io::write_model(a.out, with_training(*learner, a.scans)); !s.ok()) return fail(s);
  if (const Status s = write_report(); !s.ok()) return fail(s);
  if (!a.warped.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(a.warped, ec);
    if (ec) return fail(io_error(a.warped + ": cannot create the folder (" + ec.message() + ")"));
    for (std::size_t i = 0; i < learner->examples().size(); ++i) {
      const auto& e = learner->examples()[i];
      if (!e.processed) continue;
      const std::string path =
          (std::filesystem::path(a.warped) / (std::filesystem::path(a.scans[i]).stem().string() + ".ply")).string();
      if (const Status s = io::write_ply(path, e.warped); !s.ok()) return fail(s);
    }
  }
  if (!a.test.empty()) {
    const model::MorphableModel& mm = learner->model();
    const double to_mm = 1000.0 * fit::meters_per_unit(mm.unit);
    std::vector<mesh::Mesh> observed;
    MatrixXf true_shapes(mm.shape.dim(), static_cast<Eigen::Index>(a.test.size()));
    double err_sum = 0;
    for (std::size_t t = 0; t < a.test.size(); ++t) {
      report_progress(&bar, "test", static_cast<double>(t) / static_cast<double>(a.test.size()), a.test[t]);
      auto scan = io::read_mesh(a.test[t]);
      if (!scan.ok()) return fail(scan.status());
      fit::CorrespondOptions co = learner->options().correspond;
      co.method = fit::CorrespondMethod::kFitOnly;
      auto c = fit::correspond(mm, *scan, co, a.test[t], nullptr, &cancel);
      if (!c.ok()) return fail(c.status());
      if (a.truth) {
        auto truth = read_truth(a.test[t]);
        if (!truth.ok()) return fail(truth.status());
        learn::ExampleState e;
        e.warped = c->warped;
        e.pose = c->pose;
        const Truth& ref = *truths[static_cast<std::size_t>(learner->reference())];
        auto err = truth_error(e, *truth, ref);
        if (!err.ok()) return fail(err.status());
        err_sum += err->mean;
        const Matrix3Xf in_scan =
            synth::true_positions_in_scan(truth->face, truth->transform, ref.points.ref_triangle, ref.points.barycentric);
        const fit::Pose inv = c->pose.inverse();
        Matrix3Xf in_model(3, in_scan.cols());
        for (Eigen::Index v = 0; v < in_scan.cols(); ++v) in_model.col(v) = inv.apply(Vector3d(in_scan.col(v).cast<double>())).cast<float>();
        true_shapes.col(static_cast<Eigen::Index>(t)) = model::flatten(in_model);
      }
      observed.push_back(std::move(c->warped));
    }
    bar.finish();
    auto data = model::example_data(observed, false);
    if (!data.ok()) return fail(data.status());
    auto g = eval::generalization(mm.shape, *data, mm.shape.sigma2);
    if (!g.ok()) return fail(g.status());
    nlohmann::json tj;
    tj["scans"] = a.test;
    tj["generalization_observed_mm"] = *g * to_mm;
    if (a.truth) {
      model::ExampleData td;
      td.values = true_shapes;
      auto gt = eval::generalization(mm.shape, td, mm.shape.sigma2);
      if (!gt.ok()) return fail(gt.status());
      tj["generalization_truth_mm"] = *gt * to_mm;
      tj["mean_error_mm"] = err_sum / static_cast<double>(a.test.size());
    }
    test_json = tj;
    if (const Status s = write_report(); !s.ok()) return fail(s);
  }
  std::fprintf(stderr, "rmorph: wrote %s (%zu of %zu scans in the model)\n", a.out.c_str(),
               learner->reports().back().accepted.size(), learner->scans().size());
  return 0;
}

}  // namespace

void add_train(CLI::App& app, Commands& commands) {
  auto a = std::make_shared<TrainArgs>();
  CLI::App* sub = app.add_subcommand("train", "Learn correspondence and a model together from raw scans (paper sec. 4)");
  sub->add_option("SCAN", a->scans, "scans (.ply, .obj, .stl, .gltf, .glb), any tessellation, holes allowed")->required();
  sub->add_option("--out", a->out, "the model (.glb)")->required();
  sub->add_option("--reference", a->reference, "the reference scan (one of SCAN; default: automatic)");
  sub->add_option("--iterations", a->iterations, "iterations of the loop at most")->capture_default_str();
  sub->add_flag("--plain", a->plain, "the classic pipeline: flow against the reference, PCA, sigma2 = 0");
  sub->add_option("--accept", a->accept,
                  "scans always accepted: comma-separated (path, file name, stem or index), or a file of names, one "
                  "per line (the page's review list)");
  sub->add_option("--reject", a->reject, "scans never accepted: the same forms");
  sub->add_flag("--resume", a->resume, "continue from the checkpoint");
  sub->add_option("--checkpoint", a->checkpoint, "checkpoint file (default MODEL.glb.ckpt)");
  sub->add_option("--report", a->report, "write a JSON report (per iteration sigma2, df, variances, accepted, errors)");
  sub->add_option("--warped", a->warped, "write every registered example as DIR/<scan name>.ply (valid = found)");
  sub->add_flag("--truth", a->truth, "read rmorph synth ground truth beside each scan; errors in the report");
  sub->add_option("--method", a->method, "correspondence after the first iteration: fit+refine, fit-only or fit+flow")
      ->capture_default_str();
  sub->add_option("--first-method", a->first_method,
                  "correspondence of the first iteration (no model yet): fit+refine (the reference deformed onto "
                  "the scan), closest-mean or reference-flow (the paper's)")
      ->capture_default_str();
  sub->add_option("--components", a->components, "components of the model (default: examples - 1)");
  sub->add_option("--threads", a->threads, "worker threads (default: all cores)");
  sub->add_option("--threshold", a->threshold, "selection: accept scores up to this")->capture_default_str();
  sub->add_option("--seed", a->seed, "seed of the fits")->capture_default_str();
  sub->add_option("--test", a->test, "held-out scans for generalization (after training)");
  commands.push_back({sub, [a, sub] { return run_train(*a, *sub); }});
}

}  // namespace rmorph::cli
