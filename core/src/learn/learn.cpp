// The iterative learning algorithm of Basso, Vetter, Blanz, "Regularized 3D Morphable Models", sec. 4
// (steps 1–9): correspondence by core/fit (steps 4–6), automatic subset selection (selection.cpp, step 7),
// PPCA-EM with missing data (Tipping & Bishop 1999; core/model, step 8) and σ² by eq. 9 on held-out
// examples or 10-fold cross-validation (step 9). The plain pipeline it is compared with is the classic
// one (Blanz & Vetter 1999): flow against the reference, PCA, σ² = 0. See learn.hpp.
#include "rmorph/learn/learn.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <mutex>
#include <set>

#include "rmorph/align/align.hpp"
#include "rmorph/common/threads.hpp"

namespace rmorph::learn {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

/// The fit seed of example `example` at iteration `iteration`: independent of order and threads.
std::uint64_t example_seed(std::uint64_t seed, int iteration, int example) {
  return splitmix64(splitmix64(splitmix64(seed) ^ static_cast<std::uint64_t>(iteration)) ^
                    static_cast<std::uint64_t>(example));
}

/// Per-vertex mean fill of the missing vertices (plain mode: no missing-data handling); vertices no
/// example has get `fallback` (the current mean). Returns d×m complete values.
MatrixXf mean_filled(const model::ExampleData& data, const VectorXf& fallback) {
  MatrixXf out = data.values;
  const Eigen::Index n = data.num_vertices(), m = data.count();
  for (Eigen::Index v = 0; v < n; ++v) {
    Vector3d sum = Vector3d::Zero();
    int count = 0;
    for (Eigen::Index j = 0; j < m; ++j) {
      if (!data.is_observed(v, j)) continue;
      sum += data.values.block<3, 1>(3 * v, j).cast<double>();
      ++count;
    }
    const Vector3f fill = count > 0 ? Vector3f((sum / count).cast<float>()) : Vector3f(fallback.segment<3>(3 * v));
    for (Eigen::Index j = 0; j < m; ++j)
      if (!data.is_observed(v, j)) out.block<3, 1>(3 * v, j) = fill;
  }
  return out;
}

}  // namespace

fit::CorrespondOptions LearnOptions::default_correspond_options() {
  fit::CorrespondOptions o;
  o.fit.iterations = 20;
  // The loop's early models are built from a few examples, so a real face can lie many standard
  // deviations out in them; the "not a face" refusal is for a user's fit with a finished model. Here
  // step 7 judges the correspondence instead.
  o.fit.refuse_mean_alpha2 = 0.0;
  return o;
}

model::EmOptions LearnOptions::default_em_options() {
  model::EmOptions o;
  o.max_iterations = 200;
  return o;
}

Status validate(const LearnOptions& o) {
  const auto bad = [](const std::string& what) { return invalid_argument("learn options: " + what); };
  if (o.iterations < 1) return bad("iterations must be at least 1");
  if (o.components < -1 || o.components == 0) return bad("components must be -1 (all) or >= 1");
  if (o.cv_folds < 2) return bad("cv_folds must be at least 2");
  if (!(o.sigma2_fixed >= 0) || !(o.sigma2_texture_fixed >= 0)) return bad("the fixed sigma2 must be >= 0");
  if (o.first_method != fit::CorrespondMethod::kClosestMean && o.first_method != fit::CorrespondMethod::kReferenceFlow &&
      o.first_method != fit::CorrespondMethod::kFitRefine)
    return bad("first_method must be closest-mean, reference-flow or fit+refine (the first model has no components to "
               "fit: fit+refine aligns the reference rigidly and deforms it onto the scan)");
  if (o.max_new_per_iteration < -1) return bad("max_new_per_iteration must be -1, 0 or positive");
  const SelectionOptions& s = o.selection;
  if (!(s.threshold > 0) || !(s.max_flipped > 0) || !(s.max_edge_rms > 0) || !(s.max_rough_rms > 0) ||
      !(s.spike_edges > 0) || !(s.max_spikes > 0) || !(s.min_found >= 0 && s.min_found <= 1) || !(s.smooth_mm >= 0))
    return bad("selection limits must be > 0 (min_found in [0, 1], smooth_mm >= 0)");
  RMORPH_RETURN_IF_ERROR(fit::validate(o.correspond.fit));
  return ok_status();
}

StatusOr<int> choose_reference(const std::vector<mesh::Mesh>& scans, ProgressSink* progress,
                               const CancelToken* cancel, int threads) {
  struct Candidate {
    int index;
    double area;  // m²
  };
  std::vector<Candidate> all;
  for (std::size_t i = 0; i < scans.size(); ++i) {
    const mesh::Mesh& s = scans[i];
    if (s.has_mask() && s.num_valid() != s.num_vertices()) continue;
    const auto unit = align::guess_unit(s);
    if (!unit.ok()) continue;
    const double area = mesh::triangle_areas(s).sum() / (unit->units_per_metre * unit->units_per_metre);
    all.push_back({static_cast<int>(i), area});
  }
  if (all.empty()) return invalid_argument("learn: no scan can be the reference (each has missing vertices or no unit)");
  std::stable_sort(all.begin(), all.end(), [](const Candidate& a, const Candidate& b) { return a.area > b.area; });
  std::vector<Candidate> cands;
  for (const Candidate& c : all)
    if (c.area >= 0.9 * all.front().area && cands.size() < 3) cands.push_back(c);
  if (cands.size() == 1 || scans.size() < 3) return cands.front().index;
  int best = cands.front().index;
  double best_rms = std::numeric_limits<double>::infinity();
  for (std::size_t c = 0; c < cands.size(); ++c) {
    if (is_cancelled(cancel)) return cancelled("choosing the reference cancelled");
    report_progress(progress, "reference", static_cast<double>(c) / static_cast<double>(cands.size()), "typicality");
    const mesh::Mesh& ref = scans[static_cast<std::size_t>(cands[c].index)];
    align::AlignOptions ao;
    ao.threads = thread_count(threads) > 1 ? 1 : 0;  // the alignments below already run in parallel
    RMORPH_ASSIGN_OR_RETURN(const align::Aligner aligner, align::Aligner::create(ref, ao));
    const auto ref_unit = align::guess_unit(ref);
    const int others = static_cast<int>(scans.size()) - 1, take = std::min(8, others);
    // Each alignment writes its own slot (a failed one counts as infinitely far), so the order the
    // threads finish in does not matter; Aligner::align is const.
    std::vector<double> rms(static_cast<std::size_t>(take), std::numeric_limits<double>::infinity());
    std::atomic<bool> was_cancelled{false};
    parallel_for(take, thread_count(threads), [&](int t) {
      int j = static_cast<int>((static_cast<long long>(t) * others) / take);
      if (j >= cands[c].index) ++j;  // skip the candidate itself
      auto a = aligner.align(scans[static_cast<std::size_t>(j)], nullptr, cancel);
      if (a.ok()) {
        rms[static_cast<std::size_t>(t)] = a->rms / ref_unit->units_per_metre;
      } else if (a.status().code() == StatusCode::kCancelled) {
        was_cancelled = true;
      }
    });
    if (was_cancelled || is_cancelled(cancel)) return cancelled("choosing the reference cancelled");
    std::nth_element(rms.begin(), rms.begin() + static_cast<std::ptrdiff_t>(rms.size() / 2), rms.end());
    const double med = rms[rms.size() / 2];
    if (med < best_rms) {
      best_rms = med;
      best = cands[c].index;
    }
  }
  report_progress(progress, "reference", 1.0, "chosen");
  return best;
}

StatusOr<Learner> Learner::create(std::vector<mesh::Mesh> scans, std::vector<std::string> names,
                                  const LearnOptions& options, ProgressSink* progress, const CancelToken* cancel) {
  RMORPH_RETURN_IF_ERROR(validate(options));
  const int m = static_cast<int>(scans.size());
  if (m < 2) return invalid_argument("learn: at least 2 scans are needed, got " + std::to_string(m));
  if (names.empty()) {
    for (int i = 0; i < m; ++i) names.push_back("scan " + std::to_string(i));
  }
  if (static_cast<int>(names.size()) != m) {
    return invalid_argument("learn: " + std::to_string(names.size()) + " names for " + std::to_string(m) + " scans");
  }
  {
    mesh::ValidateOptions vo;
    vo.reject_duplicate_triangles = false;
    for (int i = 0; i < m; ++i) {
      const Status s = mesh::validate(scans[static_cast<std::size_t>(i)], vo);
      if (!s.ok()) return s.with_context(names[static_cast<std::size_t>(i)]);
    }
  }
  std::set<int> acc(options.accept.begin(), options.accept.end()), rej(options.reject.begin(), options.reject.end());
  for (const int i : acc)
    if (i < 0 || i >= m) return invalid_argument("learn: accept index " + std::to_string(i) + " is not a scan (0.." + std::to_string(m - 1) + ")");
  for (const int i : rej) {
    if (i < 0 || i >= m) return invalid_argument("learn: reject index " + std::to_string(i) + " is not a scan (0.." + std::to_string(m - 1) + ")");
    if (acc.count(i)) return invalid_argument("learn: " + names[static_cast<std::size_t>(i)] + " is both accepted and rejected");
  }
  int ref = options.reference;
  if (ref == -1) {
    RMORPH_ASSIGN_OR_RETURN(ref, choose_reference(scans, progress, cancel, options.threads));
  } else if (ref < 0 || ref >= m) {
    return invalid_argument("learn: reference index " + std::to_string(ref) + " is not a scan (0.." + std::to_string(m - 1) + ")");
  }
  const mesh::Mesh& rs = scans[static_cast<std::size_t>(ref)];
  const std::string& rname = names[static_cast<std::size_t>(ref)];
  if (rej.count(ref)) return invalid_argument("learn: the reference " + rname + " cannot be rejected");
  bool texture = options.texture;
  for (const auto& s : scans) texture = texture && s.has_colors();
  // Step 1: the model is the reference (its topology, frame and unit; inches become millimetres).
  RMORPH_ASSIGN_OR_RETURN(fit::ReferenceModel rm, fit::reference_model(rs, texture, "learn: the reference " + rname));

  Learner l;
  l.options_ = options;
  l.reference_ = ref;
  model::MorphableModel& mm = l.model_;
  mm = std::move(rm.model);
  l.reference_scale_ = rm.reference_per_model_unit;
  mm.generator = options.plain ? "rmorph train --plain" : "rmorph train";
  l.examples_.resize(static_cast<std::size_t>(m));
  l.scans_ = std::move(scans);
  l.names_ = std::move(names);
  return l;
}

StatusOr<IterationReport> Learner::step(ProgressSink* progress, const CancelToken* cancel) {
  if (done_) return invalid_argument("learn: the loop is done");
  const int m = static_cast<int>(scans_.size());
  const int j = iteration_ + 1;
  IterationReport report;
  report.iteration = j;
  const bool first_model = model_.shape.components() == 0;
  const fit::CorrespondMethod method = options_.plain ? fit::CorrespondMethod::kReferenceFlow
                                       : first_model   ? options_.first_method
                                                       : options_.method;
  report.method = fit::method_name(method);
  const bool last = options_.plain || j >= options_.iterations;

  // Steps 3–6, in parallel: every example not yet in A.
  auto t0 = Clock::now();
  std::vector<int> todo;
  for (int i = 0; i < m; ++i)
    if (!examples_[static_cast<std::size_t>(i)].accepted) todo.push_back(i);
  std::vector<ExampleState> fresh(todo.size());
  std::vector<Status> errors(todo.size());
  const mesh::Mesh mean = model::mean_mesh(model_);
  std::mutex progress_mutex;
  std::atomic<int> finished{0};
  std::atomic<bool> stop{false};
  parallel_for(static_cast<int>(todo.size()), thread_count(options_.threads), [&](int t) {
    if (stop.load() || is_cancelled(cancel)) {
      stop = true;
      return;
    }
    const int i = todo[static_cast<std::size_t>(t)];
    ExampleState& e = fresh[static_cast<std::size_t>(t)];
    e.processed = true;
    if (i == reference_ && first_model) {
      // The reference in its own topology: every vertex found, the pose only the unit change.
      e.warped = mean;
      e.warped.valid = MaskX::Ones(mean.num_vertices());
      if (scans_[static_cast<std::size_t>(i)].has_colors() && !model_.has_texture())
        e.warped.colors = scans_[static_cast<std::size_t>(i)].colors;
      e.pose = fit::Pose{};
      e.pose.scale = reference_scale_;
      e.found_fraction = 1.0;
    } else {
      fit::CorrespondOptions co = options_.correspond;
      co.method = method;
      co.fit.seed = example_seed(options_.seed, j, i);
      // The first step's model is the reference scan: its approximation is drawn with the reference's
      // own texture image where it has one (the model holds only its vertex colours).
      if (first_model && scans_[static_cast<std::size_t>(reference_)].has_texture() &&
          scans_[static_cast<std::size_t>(reference_)].num_triangles() == model_.triangles.cols()) {
        co.approximation_texture = scans_[static_cast<std::size_t>(reference_)].texture;
      }
      if (thread_count(options_.threads) > 1) {  // the examples run in parallel
        co.fit.align.threads = 1;
        co.fit.threads = 1;
        co.refine.threads = 1;
      }
      auto c = fit::correspond(model_, scans_[static_cast<std::size_t>(i)], co, names_[static_cast<std::size_t>(i)],
                               nullptr, cancel);
      if (!c.ok()) {
        if (c.status().code() == StatusCode::kCancelled) stop = true;
        errors[static_cast<std::size_t>(t)] = c.status();
        e.processed = false;
        e.reason = c.status().message();
      } else {
        e.warped = std::move(c->warped);
        e.pose = c->pose;
        e.found_fraction = c->found_fraction;
      }
    }
    if (e.processed) {
      auto s = score_example(e.warped, mean, options_.selection, 0.001 / fit::meters_per_unit(model_.unit));
      if (s.ok()) e.score = *s;
    }
    const int done = ++finished;
    std::lock_guard<std::mutex> lock(progress_mutex);
    report_progress(progress, "correspond", static_cast<double>(done) / static_cast<double>(todo.size()),
                    names_[static_cast<std::size_t>(i)]);
  });
  if (stop.load() || is_cancelled(cancel)) return cancelled("learning cancelled during iteration " + std::to_string(j));
  report.seconds_correspond = seconds_since(t0);

  // Step 7: select A_{j+1} ⊇ A_j.
  t0 = Clock::now();
  const std::set<int> acc(options_.accept.begin(), options_.accept.end());
  const std::set<int> rej(options_.reject.begin(), options_.reject.end());
  std::vector<int> take, candidates;
  for (std::size_t t = 0; t < todo.size(); ++t) {
    const int i = todo[t];
    ExampleState& e = fresh[t];
    report.processed.push_back(i);
    if (!e.processed) continue;  // its correspondence failed: e.reason says why
    if (rej.count(i)) {
      e.reason = "rejected by the supervisor";
    } else if (options_.plain || acc.count(i) || (i == reference_ && first_model)) {
      take.push_back(i);
    } else if (!e.score.acceptable(options_.selection)) {
      e.reason = e.score.reasons;
    } else {
      candidates.push_back(static_cast<int>(t));
    }
  }
  std::stable_sort(candidates.begin(), candidates.end(),
                   [&](int a, int b) { return fresh[static_cast<std::size_t>(a)].score.score < fresh[static_cast<std::size_t>(b)].score.score; });
  std::size_t cap = candidates.size();
  if (!last && options_.max_new_per_iteration != 0) {
    const int per = options_.max_new_per_iteration > 0
                        ? options_.max_new_per_iteration
                        : (m - 1 + options_.iterations - 1) / options_.iterations;
    cap = std::min(cap, static_cast<std::size_t>(per));
  }
  for (std::size_t c = 0; c < candidates.size(); ++c) {
    const int t = candidates[c];
    if (c < cap) {
      take.push_back(todo[static_cast<std::size_t>(t)]);
    } else {
      fresh[static_cast<std::size_t>(t)].reason = "not among the " + std::to_string(cap) + " best scores this iteration";
    }
  }
  // Bootstrap: a model needs two examples. When A would hold fewer, the unrejected example with the lowest
  // score gets in even over the threshold (its score stays in the report).
  int in_a = static_cast<int>(take.size());
  for (int i = 0; i < m; ++i) in_a += examples_[static_cast<std::size_t>(i)].accepted ? 1 : 0;
  if (in_a < 2) {
    int best = -1;
    for (std::size_t t = 0; t < todo.size(); ++t) {
      const int i = todo[t];
      if (!fresh[t].processed || rej.count(i) || std::find(take.begin(), take.end(), i) != take.end()) continue;
      if (best < 0 || fresh[t].score.score < fresh[static_cast<std::size_t>(best)].score.score) best = static_cast<int>(t);
    }
    if (best >= 0) take.push_back(todo[static_cast<std::size_t>(best)]);
  }
  std::sort(take.begin(), take.end());
  std::vector<int> subset;
  for (int i = 0; i < m; ++i) {
    const bool now = std::binary_search(take.begin(), take.end(), i);
    if (examples_[static_cast<std::size_t>(i)].accepted || now) subset.push_back(i);
  }
  report.newly_accepted = take;
  report.accepted = subset;
  const bool final = last || static_cast<int>(subset.size()) == m;
  report.final = final;
  report.seconds_select = seconds_since(t0);

  // The new state (committed only once the model is rebuilt: a cancel leaves the learner as it was).
  std::vector<ExampleState> next = examples_;
  for (std::size_t t = 0; t < todo.size(); ++t) {
    ExampleState& e = fresh[t];
    const int i = todo[t];
    if (std::binary_search(take.begin(), take.end(), i)) {
      e.accepted = true;
      e.accepted_iteration = j;
      e.reason.clear();
    }
    next[static_cast<std::size_t>(i)] = std::move(e);
  }
  std::swap(examples_, next);  // rebuild reads the new warps
  model::MorphableModel previous = model_;
  if (subset.size() < 2) {
    if (final) {
      // Name the most promising rejected example and why, so the one line says what to change.
      int best = -1;
      for (int i = 0; i < m; ++i) {
        const ExampleState& e = examples_[static_cast<std::size_t>(i)];
        if (!e.accepted && e.processed && (best < 0 || e.score.score < examples_[static_cast<std::size_t>(best)].score.score))
          best = i;
      }
      std::string why;
      if (best >= 0) {
        const ExampleState& e = examples_[static_cast<std::size_t>(best)];
        why = "; the best rejected, " + names_[static_cast<std::size_t>(best)] + ": " + e.reason;
      }
      std::swap(examples_, next);
      return invalid_data("learn: fewer than 2 examples are in the training set after the last iteration (" +
                          std::to_string(subset.size()) + ")" + why);
    }
    report.components = 0;
    report.sigma2_source = "em";
  } else {
    const Status s = rebuild(report, final, progress, cancel);
    if (!s.ok()) {
      std::swap(examples_, next);
      model_ = std::move(previous);
      return s;
    }
  }
  ++iteration_;
  done_ = final;
  reports_.push_back(report);
  return report;
}

Status Learner::rebuild(IterationReport& report, bool final, ProgressSink* progress,
                        const CancelToken* cancel) {
  const auto t0 = Clock::now();
  const int m = static_cast<int>(scans_.size());
  std::vector<mesh::Mesh> train, test;
  for (int i = 0; i < m; ++i) {
    const ExampleState& e = examples_[static_cast<std::size_t>(i)];
    if (e.accepted) {
      train.push_back(e.warped);
    } else if (e.processed) {
      test.push_back(e.warped);
    }
  }
  const bool texture = model_.has_texture();
  RMORPH_ASSIGN_OR_RETURN(const model::ExampleData shape_data, model::example_data(train, false));
  model::ExampleData tex_data;
  if (texture) {
    RMORPH_ASSIGN_OR_RETURN(tex_data, model::example_data(train, true));
  }
  const int mt = static_cast<int>(train.size());
  const int k = options_.components < 0 ? mt - 1 : std::min(options_.components, mt - 1);
  model::MorphableModel out;
  out.triangles = model_.triangles;
  out.unit = model_.unit;
  out.generator = model_.generator;
  out.num_examples = mt;
  model::EmOptions em = options_.em;
  em.components = k;
  em.threads = options_.threads;
  model::CrossValidationOptions cvo;
  cvo.folds = options_.cv_folds;
  cvo.em = em;
  // Each fold learns from m − ⌈m/folds⌉ examples at least: all their components, or at most the option's.
  const int fold_train = mt - (mt + std::min(cvo.folds, mt) - 1) / std::min(cvo.folds, mt);
  cvo.em.components = options_.components < 0 ? -1 : std::max(1, std::min(options_.components, fold_train - 1));
  report.noise_cv = std::numeric_limits<double>::quiet_NaN();
  report.df_at_noise_cv = std::numeric_limits<double>::quiet_NaN();
  if (options_.plain) {
    model::PcaOptions po;
    po.max_components = k;
    RMORPH_ASSIGN_OR_RETURN(out.shape, model::build_pca(mean_filled(shape_data, model_.shape.mean), po));
    if (texture) {
      RMORPH_ASSIGN_OR_RETURN(out.texture, model::build_pca(mean_filled(tex_data, model_.texture.mean), po));
    }
    report.seconds_build = seconds_since(t0);
    const auto t1 = Clock::now();
    out.shape.sigma2 = 0.0;
    out.texture.sigma2 = 0.0;
    report.sigma2_source = "plain";
    if (final && mt >= 3) {
      model::ExampleData filled;
      filled.values = mean_filled(shape_data, model_.shape.mean);
      RMORPH_ASSIGN_OR_RETURN(report.noise_cv, model::estimate_sigma2_cv(filled, cvo, progress, cancel));
      report.df_at_noise_cv = model::degrees_of_freedom(out.shape, report.noise_cv);
    }
    report.seconds_sigma2 = seconds_since(t1);
  } else {
    CallbackProgress em_progress([&](std::string_view, double f, std::string_view msg) {
      report_progress(progress, "build", f, msg);
    });
    RMORPH_ASSIGN_OR_RETURN(model::EmResult shape_em, model::fit_ppca(shape_data, em, &em_progress, cancel));
    report.em_iterations = shape_em.iterations;
    out.shape = std::move(shape_em.model);
    if (texture) {
      RMORPH_ASSIGN_OR_RETURN(model::EmResult tex_em, model::fit_ppca(tex_data, em, &em_progress, cancel));
      out.texture = std::move(tex_em.model);
    }
    report.seconds_build = seconds_since(t0);
    const auto t1 = Clock::now();
    // Step 9.
    const bool cv = (final || options_.sigma2_mode == Sigma2Mode::kCv || test.empty()) && mt >= 3;
    if (options_.sigma2_mode == Sigma2Mode::kFixed) {
      out.shape.sigma2 = options_.sigma2_fixed;
      if (texture) out.texture.sigma2 = options_.sigma2_texture_fixed;
      report.sigma2_source = "fixed";
    } else if (cv) {
      RMORPH_ASSIGN_OR_RETURN(out.shape.sigma2, model::estimate_sigma2_cv(shape_data, cvo, progress, cancel));
      if (texture) {
        RMORPH_ASSIGN_OR_RETURN(out.texture.sigma2, model::estimate_sigma2_cv(tex_data, cvo, progress, cancel));
      }
      report.sigma2_source = "cv";
      report.noise_cv = out.shape.sigma2;
    } else if (!test.empty()) {
      RMORPH_ASSIGN_OR_RETURN(const model::ExampleData shape_test, model::example_data(test, false));
      RMORPH_ASSIGN_OR_RETURN(out.shape.sigma2, model::estimate_sigma2_heldout(out.shape, shape_test));
      if (texture) {
        RMORPH_ASSIGN_OR_RETURN(const model::ExampleData tex_test, model::example_data(test, true));
        RMORPH_ASSIGN_OR_RETURN(out.texture.sigma2, model::estimate_sigma2_heldout(out.texture, tex_test));
      }
      report.sigma2_source = "heldout";
    } else {
      report.sigma2_source = "em";  // two examples, nothing held out: EM's own σ²
    }
    report.seconds_sigma2 = seconds_since(t1);
    if (!std::isnan(report.noise_cv)) report.df_at_noise_cv = model::degrees_of_freedom(out.shape, report.noise_cv);
  }
  RMORPH_RETURN_IF_ERROR(out.check());
  report.components = static_cast<int>(out.shape.components());
  report.sigma2_shape = out.shape.sigma2;
  report.sigma2_texture = out.texture.sigma2;
  report.df_shape = model::degrees_of_freedom(out.shape, out.shape.sigma2);
  report.variance_sum_shape = model::variance_sum(out.shape);
  model_ = std::move(out);
  return ok_status();
}

StatusOr<LearnResult> learn(std::vector<mesh::Mesh> scans, std::vector<std::string> names, const LearnOptions& options,
                            ProgressSink* progress, const CancelToken* cancel) {
  RMORPH_ASSIGN_OR_RETURN(Learner l, Learner::create(std::move(scans), std::move(names), options, progress, cancel));
  while (!l.done()) {
    RMORPH_RETURN_IF_ERROR(l.step(progress, cancel).status());
  }
  LearnResult r;
  r.model = l.model();
  r.examples = l.examples();
  r.reports = l.reports();
  r.reference = l.reference();
  return r;
}

}  // namespace rmorph::learn
