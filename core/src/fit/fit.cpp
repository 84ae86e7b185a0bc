// The MAP fit of a morphable model to a scan by stochastic Newton descent: the paper's sec. 4, step 4,
// after Blanz & Vetter, "A morphable model for the synthesis of 3D faces" (SIGGRAPH 1999, sec. 4.1:
// stochastic subsets of points, Newton steps with the prior's Hessian, coarse-to-fine) and Romdhani &
// Vetter (2005). The data term is point-to-plane (Chen & Medioni 1992) on the overlap only; matches are
// rejected on the scan's boundary (Turk & Levoy 1994) and by normal compatibility; residuals are weighted
// by Huber's function on a MAD scale. See fit.hpp for the energy and the schedule.
#include "rmorph/fit/fit.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <numeric>
#include <string>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>

#include "rmorph/common/memory.hpp"
#include "rmorph/common/threads.hpp"
#include "rmorph/model/linear_model.hpp"

namespace rmorph::fit {
namespace {

constexpr double kPi = 3.14159265358979323846;



std::uint64_t splitmix64(std::uint64_t& state) {
  std::uint64_t z = (state += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

Eigen::Matrix3d rotation_exp(const Vector3d& w) {
  const double angle = w.norm();
  if (angle < 1e-12) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
}

Vector3d rotation_log(const Eigen::Matrix3d& r) {
  const Eigen::AngleAxisd aa(r);
  return aa.angle() * aa.axis();
}

double median_abs(std::vector<double> v) {
  if (v.empty()) return 0.0;
  for (double& x : v) x = std::abs(x);
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

}  // namespace

Status validate(const FitOptions& o) {
  const auto bad = [](const std::string& what) { return invalid_argument("fit options: " + what); };
  if (o.iterations < 1) return bad("iterations must be at least 1");
  if (o.samples_first < 10 || o.samples_last < o.samples_first)
    return bad("samples_first must be >= 10 and samples_last >= samples_first");
  if (o.components_first < 0) return bad("components_first must be >= 0");
  if (!(o.sigma2_data >= 0)) return bad("sigma2_data must be >= 0");
  if (!(o.max_distance_first > 0)) return bad("max_distance_first must be > 0");
  if (!(o.gate_robust_factor > 0)) return bad("gate_robust_factor must be > 0");
  if (!(o.max_normal_angle_deg > 0 && o.max_normal_angle_deg <= 180)) return bad("max_normal_angle_deg must be in (0, 180]");
  if (!(o.huber_k > 0)) return bad("huber_k must be > 0");
  if (!(o.prior_rotation_deg > 0 && o.prior_translation > 0 && o.prior_log_scale > 0))
    return bad("the pose prior's sigmas must be > 0");
  if (o.initial_pose) {
    const Pose& p = *o.initial_pose;
    if (!(p.scale > 0) || !std::isfinite(p.scale) || !p.rotation.allFinite() || !p.translation.allFinite())
      return bad("initial_pose must have a finite, positive scale and finite rotation and translation");
  }
  return ok_status();
}

StatusOr<std::shared_ptr<const PreparedModel>> PreparedModel::create(const model::MorphableModel& model) {
  RMORPH_RETURN_IF_ERROR(model.check());
  const double mpu = meters_per_unit(model.unit);
  if (mpu == 0.0) return invalid_argument("fit: the model's unit \"" + model.unit + "\" is not m, cm or mm");
  auto p = std::shared_ptr<PreparedModel>(new PreparedModel());
  p->model_ = &model;
  const mesh::Mesh mean = model::mean_mesh(model);
  p->mean_normals_ = mesh::vertex_normals(mean);
  p->model_center_ = mean.positions.cast<double>().rowwise().mean();
  p->model_diagonal_ = mesh::bounds(mean).diagonal();
  if (!(p->model_diagonal_ > 0)) return invalid_argument("fit: the model's mean shape has zero size");
  align::AlignOptions ao;
  ao.reference_unit.units_per_metre = 1.0 / mpu;
  RMORPH_ASSIGN_OR_RETURN(align::Aligner aligner, align::Aligner::create(mean, ao));
  p->aligner_.emplace(std::move(aligner));
  // The row-major copy (3n × k floats: 60 MB at 50k vertices × 100). Most of its cost was the first
  // touch of fresh pages, not the copy: 0.17 s of 0.21 s for 60 MB on the benchmark machine. Asking for
  // transparent huge pages on the untouched buffer first cuts the page faults ~512× where the kernel
  // allows it (Linux "madvise" mode); elsewhere, or when refused, it is the same copy.
  // With an expression part the fitted basis is [C_s | C_e], both priors N(0, I), its columns ordered by
  // norm (wᵢ, descending) so that the coarse-to-fine schedule frees the largest shape and expression
  // components first; column_source_ maps each back. Without one it is C_s in its own order.
  const Eigen::Index ks = model.shape.components();
  const Eigen::Index ke = model.has_expression() ? model.expression.components() : 0;
  std::vector<std::pair<double, int>> order;
  for (Eigen::Index j = 0; j < ks; ++j) order.emplace_back(model.shape.w[j], static_cast<int>(j));
  for (Eigen::Index j = 0; j < ke; ++j) order.emplace_back(model.expression.w[j], -1 - static_cast<int>(j));
  std::stable_sort(order.begin(), order.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  p->basis_rows_.resize(model.shape.basis.rows(), ks + ke);
  advise_huge_pages(p->basis_rows_.data(), sizeof(float) * static_cast<std::size_t>(p->basis_rows_.size()));
  if (ke == 0) {
    p->basis_rows_ = model.shape.basis;
  } else {
    for (std::size_t c = 0; c < order.size(); ++c) {
      const int src = order[c].second;
      p->basis_rows_.col(static_cast<Eigen::Index>(c)) = src >= 0 ? model.shape.basis.col(src) : model.expression.basis.col(-1 - src);
    }
  }
  for (const auto& o : order) p->column_source_.push_back(o.second);
  return std::shared_ptr<const PreparedModel>(std::move(p));
}

StatusOr<Fitter> Fitter::create(const model::MorphableModel& model, const mesh::Mesh& scan, const FitOptions& options,
                                const std::string& scan_name, ProgressSink* progress, const CancelToken* cancel) {
  RMORPH_RETURN_IF_ERROR(validate(options));
  RMORPH_ASSIGN_OR_RETURN(auto prepared, PreparedModel::create(model));
  return create(std::move(prepared), scan, options, scan_name, progress, cancel);
}

StatusOr<Fitter> Fitter::create(std::shared_ptr<const PreparedModel> prepared, const mesh::Mesh& scan,
                                const FitOptions& options, const std::string& scan_name, ProgressSink* progress,
                                const CancelToken* cancel) {
  RMORPH_RETURN_IF_ERROR(validate(options));
  if (!prepared) return invalid_argument("fit: no prepared model");
  const model::MorphableModel& model = prepared->model();
  if (model.shape.components() == 0 && options.max_components != 0) {
    return invalid_argument("fit: the model has no shape components (set max_components = 0 to fit the pose alone)");
  }
  {
    mesh::ValidateOptions vo;
    vo.reject_duplicate_triangles = false;  // harmless for closest points; real scans have them
    const Status s = mesh::validate(scan, vo);
    if (!s.ok()) return s.with_context(scan_name);
  }
  Fitter f;
  f.prepared_ = prepared;
  f.model_ = &model;
  f.scan_ = &scan;
  f.scan_name_ = scan_name;
  f.options_ = options;
  auto matcher = mesh::ScanMatcher::build(scan);
  if (!matcher.ok()) return invalid_argument(scan_name + ": " + matcher.status().message());
  f.matcher_.emplace(std::move(*matcher));

  f.sigma2_floor_ = options.sigma2_data > 0 ? options.sigma2_data : model.shape.sigma2;
  if (!(f.sigma2_floor_ > 0)) f.sigma2_floor_ = 1e-8 * std::max(model::variance_sum(model.shape), 1e-30);

  if (options.initial_pose) {
    f.initial_pose_ = *options.initial_pose;
  } else {
    align::AlignOptions ao = options.align;
    // 30 coarse ICP iterations per start rather than 12: on partial scans (half the face missing) a
    // mirrored start can lead after 12 and lose after 30 (measured on synth scans, tests/fit).
    ao.coarse_iterations = std::max(ao.coarse_iterations, 30);
    auto aligned = prepared->aligner_->align(scan, ao, progress, cancel);
    if (!aligned.ok()) return aligned.status().with_context(scan_name);
    f.initial_pose_ = aligned->transform.inverse();  // scan → model, inverted
    f.alignment_ = std::move(*aligned);
  }
  f.pose_ = f.initial_pose_;
  f.matcher_->set_normal_sign(f.winding_sign());
  const int k_all = static_cast<int>(prepared->basis_rows_.cols());
  const int k_max = options.max_components < 0 ? k_all : std::min(k_all, options.max_components);
  f.alpha_ = VectorXd::Zero(k_max);
  f.components_ = std::min(k_max, options.components_first);
  f.rng_state_ = options.seed;
  return f;
}

double Fitter::winding_sign() const {
  // Scans whose triangles wind clockwise seen from outside (an exporter's convention, a mirrored
  // conversion) have normals pointing into the head: every match would fail the normal test. The vote:
  // at up to 2,000 mean-shape vertices under the initial pose, the sign of scan normal · model normal at
  // the closest scan point within the first gate, counted where they are clearly (anti-)parallel.
  const Eigen::Index n = model_->num_vertices();
  const Eigen::Index step = std::max<Eigen::Index>(1, n / 2000);
  const double gate = options_.max_distance_first * prepared_->model_diagonal_ * pose_.scale;
  Eigen::Index agree = 0, oppose = 0;
  for (Eigen::Index v = 0; v < n; v += step) {
    const Vector3d y = pose_.apply(Vector3d(model_->shape.mean.segment<3>(3 * v).cast<double>()));
    const mesh::ClosestPoint cp = matcher_->index().closest(y, gate);
    if (cp.triangle < 0) continue;
    const Vector3d sn = matcher_->normal_at(cp);
    if (sn.squaredNorm() < 1e-24) continue;
    const double c = sn.normalized().dot(pose_.rotation * prepared_->mean_normals_.col(v).cast<double>());
    agree += c > 0.5 ? 1 : 0;
    oppose += c < -0.5 ? 1 : 0;
  }
  return oppose > agree ? -1.0 : 1.0;
}

Vector3d Fitter::model_point(Eigen::Index vertex, int components) const {
  const auto& s = model_->shape;
  Vector3d x = s.mean.segment<3>(3 * vertex).cast<double>();
  const auto& rows = prepared_->basis_rows_;
  const Eigen::Index k = rows.cols();
  const float* r0 = rows.data() + 3 * vertex * k;  // rows 3v, 3v+1, 3v+2, each k floats
  for (int i = 0; i < components; ++i) {
    const double a = alpha_[i];
    x[0] += a * r0[i];
    x[1] += a * r0[k + i];
    x[2] += a * r0[2 * k + i];
  }
  return x;
}

mesh::ScanMatch Fitter::match(const Vector3d& y, const Vector3d& model_normal, double gate) const {
  return matcher_->match(y, model_normal, gate, std::cos(options_.max_normal_angle_deg * kPi / 180.0));
}

StatusOr<FitStepReport> Fitter::step() {
  if (done()) return invalid_argument("fit: all iterations are done");
  const Eigen::Index n = model_->num_vertices();
  const int iters = options_.iterations;
  const double t = iters > 1 ? static_cast<double>(iteration_) / (iters - 1) : 1.0;
  const int k_max = static_cast<int>(alpha_.size());

  FitStepReport rep;
  rep.iteration = iteration_;
  components_ = std::max(components_, static_cast<int>(std::lround(
      options_.components_first + (k_max - options_.components_first) * std::min(1.0, 1.5 * t))));
  components_ = std::min(components_, k_max);
  const int c = components_;
  rep.components = c;
  const double samples =
      options_.samples_first * std::pow(static_cast<double>(options_.samples_last) / options_.samples_first, t);
  const Eigen::Index count = std::min<Eigen::Index>(n, static_cast<Eigen::Index>(std::lround(samples)));
  rep.samples = static_cast<int>(count);

  const double s = pose_.scale;
  const double gate_first = options_.max_distance_first * prepared_->model_diagonal_ * s;
  double gate = gate_first;
  if (robust_scale_ >= 0) {
    gate = std::min(gate_first, std::max(options_.gate_robust_factor * robust_scale_, 3.0 * std::sqrt(sigma2_floor_) * s));
  }
  rep.gate = gate;

  // The random subset: distinct model vertices (partial Fisher–Yates over 0..n-1).
  std::vector<Eigen::Index> pick(static_cast<std::size_t>(n));
  std::iota(pick.begin(), pick.end(), Eigen::Index{0});
  for (Eigen::Index i = 0; i < count; ++i) {
    const Eigen::Index j = i + static_cast<Eigen::Index>(splitmix64(rng_state_) % static_cast<std::uint64_t>(n - i));
    std::swap(pick[static_cast<std::size_t>(i)], pick[static_cast<std::size_t>(j)]);
  }

  const Vector3d center = pose_.apply(prepared_->model_center_);
  const int p = c + 7;  // α (c), ω (3), δt (3), δ log s (1)
  // One Jacobian row and residual per sample (the energy of fit.hpp linearised at the current α, ρ): rows are
  // filled in blocks on options_.threads workers, each sample alone, then the matched ones are moved up
  // in sample order, so the system does not depend on the thread count.
  MatrixXd jac(count, p);
  VectorXd res(count);
  std::vector<std::uint8_t> matched(static_cast<std::size_t>(count), 0);
  const Eigen::Index kb = prepared_->basis_rows_.cols();
  constexpr Eigen::Index kBlock = 256;
  const int blocks = static_cast<int>((count + kBlock - 1) / kBlock);
  parallel_for(blocks, thread_count(options_.threads), [&](int b) {
    for (Eigen::Index i = b * kBlock; i < std::min<Eigen::Index>(count, (b + 1) * kBlock); ++i) {
      const Eigen::Index v = pick[static_cast<std::size_t>(i)];
      const Vector3d x = model_point(v, c);
      const Vector3d y = pose_.apply(x);
      const Vector3d nm = pose_.rotation * prepared_->mean_normals_.col(v).cast<double>();
      const mesh::ScanMatch mt = match(y, nm, gate);
      if (!mt.ok) continue;
      const Vector3d& nrm = mt.normal;
      res[i] = nrm.dot(y - mt.point);
      const Vector3d a = s * (pose_.rotation.transpose() * nrm);  // ∂r/∂x_model
      const float* r0 = prepared_->basis_rows_.data() + 3 * v * kb;
      for (int j = 0; j < c; ++j) jac(i, j) = a[0] * r0[j] + a[1] * r0[kb + j] + a[2] * r0[2 * kb + j];
      jac.row(i).segment<3>(c) = (y - center).cross(nrm).transpose();
      jac.row(i).segment<3>(c + 3) = nrm.transpose();
      jac(i, c + 6) = nrm.dot(y - center);
      matched[static_cast<std::size_t>(i)] = 1;
    }
  });
  Eigen::Index m = 0;
  for (Eigen::Index i = 0; i < count; ++i) {
    if (!matched[static_cast<std::size_t>(i)]) continue;
    if (m != i) {
      jac.row(m) = jac.row(i);
      res[m] = res[i];
    }
    ++m;
  }
  rep.matched = static_cast<int>(m);
  if (m < 10) {
    return invalid_data(
        "fit: fewer than 10 model vertices match the scan (is the scan a face, in a pose near the "
                  "initial one?)");
  }
  std::vector<double> rv(res.data(), res.data() + m);
  const double scale_r = std::max(1.4826 * median_abs(rv), 1e-12 * prepared_->model_diagonal_ * s);
  robust_scale_ = scale_r;
  rep.robust_scale = scale_r;
  rep.rms = std::sqrt(res.head(m).squaredNorm() / static_cast<double>(m));
  const double sigma2_model = std::max(sigma2_floor_, (scale_r / s) * (scale_r / s));  // model unit²
  rep.sigma2_data = sigma2_model;
  const double sigma2_scan = sigma2_model * s * s;
  const double lambda = static_cast<double>(n) / static_cast<double>(count);  // subset → all vertices

  VectorXd wts(m);
  double edata = 0.0;
  for (Eigen::Index i = 0; i < m; ++i) {
    const double ar = std::abs(res[i]);
    const double kk = options_.huber_k * scale_r;
    wts[i] = ar <= kk ? 1.0 : kk / ar;
    edata += ar <= kk ? res[i] * res[i] : kk * (2 * ar - kk);  // Huber ρ, so E decreases with the IRLS step
  }
  const double wscale = lambda / sigma2_scan;
  rep.energy_data = wscale * edata;
  // H = λ/σ_R² JᵀWJ by a symmetric rank update of (√W J) (half a GEMM), g = λ/σ_R² JᵀW r.
  const MatrixXd sj = (wts.cwiseSqrt() * std::sqrt(wscale)).asDiagonal() * jac.topRows(m);
  MatrixXd h = MatrixXd::Zero(p, p);
  h.selfadjointView<Eigen::Lower>().rankUpdate(sj.transpose());
  h.triangularView<Eigen::StrictlyUpper>() = h.transpose();
  VectorXd g = sj.transpose() * (wts.cwiseSqrt() * std::sqrt(wscale)).cwiseProduct(res.head(m));

  // The prior: ‖α‖² (Hessian 2I → I with the data term's ½ convention both sides), and the pose prior.
  const Vector3d w_cur = rotation_log(pose_.rotation * initial_pose_.rotation.transpose());
  const double sr = options_.prior_rotation_deg * kPi / 180.0;
  const double st = options_.prior_translation * prepared_->model_diagonal_ * initial_pose_.scale;
  const double ss = options_.prior_log_scale;
  const Vector3d d_center = center - initial_pose_.apply(prepared_->model_center_);
  const double d_logs = std::log(s / initial_pose_.scale);
  for (int i = 0; i < c; ++i) h(i, i) += 1.0;
  g.head(c) += alpha_.head(c);
  for (int i = 0; i < 3; ++i) {
    h(c + i, c + i) += 1.0 / (sr * sr);
    h(c + 3 + i, c + 3 + i) += 1.0 / (st * st);
  }
  h(c + 6, c + 6) += 1.0 / (ss * ss);
  g.segment<3>(c) += w_cur / (sr * sr);
  g.segment<3>(c + 3) += d_center / (st * st);
  g[c + 6] += d_logs / (ss * ss);
  rep.energy_prior = alpha_.head(c).squaredNorm() + w_cur.squaredNorm() / (sr * sr) +
                     d_center.squaredNorm() / (st * st) + d_logs * d_logs / (ss * ss);

  // Gauss–Newton step with a tiny Levenberg damping on the diagonal, for rank-deficient subsets.
  for (int i = 0; i < p; ++i) h(i, i) *= 1.0 + 1e-9;
  VectorXd delta = -h.ldlt().solve(g);
  if (!delta.allFinite()) return internal_error("fit: the Gauss-Newton system is singular");
  Vector3d dw = delta.segment<3>(c);
  const double max_rot = 0.2;  // rad per step: the linearisation holds
  if (dw.norm() > max_rot) dw *= max_rot / dw.norm();
  const double dls = std::clamp(delta[c + 6], -0.2, 0.2);
  rep.step_norm = delta.head(c).norm();
  alpha_.head(c) += delta.head(c);
  const Eigen::Matrix3d e = rotation_exp(dw);
  const double es = std::exp(dls);
  pose_.scale = es * s;
  pose_.rotation = e * pose_.rotation;
  pose_.translation = es * (e * (pose_.translation - center)) + center + delta.segment<3>(c + 3);
  ++iteration_;
  steps_.push_back(rep);
  return rep;
}

namespace {

/// FitResult::warnings (see FitOptions::warn_matched, warn_rms): never a silent bad result.
std::vector<std::string> quality_warnings(const FitResult& r, double model_diagonal, const FitOptions& o) {
  std::vector<std::string> w;
  char line[256];
  if (r.matched_fraction < o.warn_matched) {
    std::snprintf(line, sizeof line, "little overlap: only %.0f %% of the model matched the scan",
                  100.0 * r.matched_fraction);
    w.emplace_back(line);
  }
  const double rms_model = r.observed_rms / r.pose.scale;  // model units
  if (rms_model > o.warn_rms * model_diagonal) {
    std::snprintf(line, sizeof line, "large residual: RMS %.3g %% of the face's size over the matched part",
                  100.0 * rms_model / model_diagonal);
    w.emplace_back(line);
  }
  if (r.alignment) {
    const align::AlignReport& a = *r.alignment;
    const double used = std::abs(std::log(a.transform.scale / a.start_scale));
    if (a.max_scale_change > 1.0 && used > 0.98 * std::log(a.max_scale_change)) {
      std::snprintf(line, sizeof line, "the alignment's scale is at the bound of its search (%s x %.3g): the scan's size "
                    "may be misread; give its unit", a.scale_source.c_str(), a.transform.scale / a.start_scale);
      w.emplace_back(line);
    }
    // The fit's own scale (pose: model → scan, so 1 / pose.scale is scan → model) far from the one its
    // start came from: the fit estimates the scale too and can drift with it (seen: a forehead-only scan
    // aligned upside down at about its size, then grown sixfold by the fit to a small residual). A unit is
    // a strong prior (a face's size in a known unit varies little), so the drift is measured from the unit's
    // scale; a size rule only says "about as large as the face", so it is measured from the scale the
    // alignment found from it (seen: a face crop in no unit, 0.6 times the model's size, aligned and
    // fitted right at 1.66 times off the size rule's scale).
    const double from = a.scale_from_size ? a.transform.scale : a.hypothesis_scale;
    const double moved = 1.0 / (r.pose.scale * from);
    if (a.max_scale_change > 1.0 && std::abs(std::log(moved)) > std::log(a.max_scale_change)) {
      const std::string of = a.scale_from_size ? "alignment's (from " + a.scale_source + ")" : a.scale_source + "'s";
      std::snprintf(line, sizeof line, "the fitted scale is %.3g times the %s: the scan may be misplaced (a small part "
                    "of a face?); give its unit or landmarks", moved, of.c_str());
      w.emplace_back(line);
    }
  }
  return w;
}

}  // namespace

StatusOr<FitResult> Fitter::finish() const {
  const Eigen::Index n = model_->num_vertices();
  const double s = pose_.scale;
  const double gate_first = options_.max_distance_first * prepared_->model_diagonal_ * s;
  const double gate = robust_scale_ >= 0
      ? std::min(gate_first, std::max(options_.gate_robust_factor * robust_scale_, 3.0 * std::sqrt(sigma2_floor_) * s))
      : gate_first;
  FitResult r;
  r.alpha = VectorXd::Zero(model_->shape.components());
  r.gamma = VectorXd::Zero(model_->has_expression() ? model_->expression.components() : 0);
  for (Eigen::Index c = 0; c < alpha_.size(); ++c) {
    const int src = prepared_->column_source_[static_cast<std::size_t>(c)];
    (src >= 0 ? r.alpha[src] : r.gamma[-1 - src]) = alpha_[c];
  }
  r.pose = pose_;
  r.initial_pose = initial_pose_;
  r.alignment = alignment_;
  const Pose to_model = pose_.inverse();
  r.steps = steps_;
  const int c = static_cast<int>(alpha_.size());
  r.warped.positions.resize(3, n);
  r.warped.triangles = model_->triangles;
  r.warped.valid = MaskX::Zero(n);
  const bool colors = scan_->has_colors() || scan_->has_texture();
  if (colors) r.warped.colors = Matrix3Xf::Zero(3, n);
  r.distance = VectorXd::Constant(n, std::numeric_limits<double>::infinity());
  double sum2 = 0.0;
  Eigen::Index matched = 0;
  for (Eigen::Index v = 0; v < n; ++v) {
    const Vector3d x = model_point(v, c);
    const Vector3d y = pose_.apply(x);
    const mesh::ScanMatch mt = match(y, pose_.rotation * prepared_->mean_normals_.col(v).cast<double>(), gate);
    if (!mt.ok) {
      r.warped.positions.col(v) = x.cast<float>();  // placeholder; the vertex is marked missing
      continue;
    }
    r.warped.positions.col(v) = to_model.apply(mt.point).cast<float>();
    if (colors) r.warped.colors.col(v) = mt.color.cast<float>();
    r.warped.valid[v] = 1;
    r.distance[v] = mt.distance;
    sum2 += mt.distance * mt.distance;
    ++matched;
  }
  if (matched == 0) return invalid_data("fit: no model vertex matches the scan");
  r.matched_fraction = static_cast<double>(matched) / static_cast<double>(n);
  r.observed_rms = std::sqrt(sum2 / static_cast<double>(matched));

  VectorXd beta;
  if (model_->has_texture()) {
    beta = VectorXd::Zero(model_->texture.components());
    if (options_.fit_texture && colors && model_->texture.components() > 0) {
      const MaskX mask = model::coordinate_mask(r.warped.valid, n);
      auto inference = model::PartialInference::create(model_->texture, mask, model::flatten(r.warped.colors));
      if (inference.ok()) beta = inference->coefficients(model_->texture.sigma2);
    }
  }
  r.beta = beta;
  r.approximation = model::instance(*model_, r.alpha, r.beta, r.gamma);
  // Not a face: a box is fitted only by coefficients far out in the tails of N(0, I) (the mean α² over
  // all components; FitOptions::refuse_mean_alpha2); refuse it rather than return a monster.
  const double mean_alpha2 = r.alpha.size() + r.gamma.size() > 0
      ? (r.alpha.squaredNorm() + r.gamma.squaredNorm()) / static_cast<double>(r.alpha.size() + r.gamma.size()) : 0.0;
  if (options_.refuse_mean_alpha2 > 0 && mean_alpha2 > options_.refuse_mean_alpha2) {
    char line[512];
    std::snprintf(line, sizeof line,
                  "%s: does not look like a face: the fitted face is %.1f standard deviations from the mean "
                  "face per component (real faces: 1.5 to 2.5); is it an object, or a part of the body the model "
                  "does not cover?", scan_name_.c_str(), std::sqrt(mean_alpha2));
    return invalid_data(line);
  }
  r.warnings = quality_warnings(r, prepared_->model_diagonal_, options_);
  r.scan_inside_out = matcher_->normal_sign() < 0;
  return r;
}

namespace {
StatusOr<FitResult> run_to_end(Fitter& fitter, ProgressSink* progress, const CancelToken* cancel) {
  while (!fitter.done()) {
    if (is_cancelled(cancel)) return cancelled("fit cancelled");
    RMORPH_ASSIGN_OR_RETURN(const FitStepReport rep, fitter.step());
    report_progress(progress, "fit", fitter.progress(),
                    "iteration " + std::to_string(rep.iteration + 1) + ", " + std::to_string(rep.components) +
                        " components, rms " + std::to_string(rep.rms));
  }
  return fitter.finish();
}
}  // namespace

StatusOr<FitResult> fit(const model::MorphableModel& model, const mesh::Mesh& scan, const FitOptions& options,
                        const std::string& scan_name, ProgressSink* progress, const CancelToken* cancel) {
  RMORPH_ASSIGN_OR_RETURN(Fitter fitter, Fitter::create(model, scan, options, scan_name, progress, cancel));
  return run_to_end(fitter, progress, cancel);
}

StatusOr<FitResult> fit(std::shared_ptr<const PreparedModel> prepared, const mesh::Mesh& scan, const FitOptions& options,
                        const std::string& scan_name, ProgressSink* progress, const CancelToken* cancel) {
  RMORPH_ASSIGN_OR_RETURN(Fitter fitter, Fitter::create(std::move(prepared), scan, options, scan_name, progress, cancel));
  return run_to_end(fitter, progress, cancel);
}

double meters_per_unit(const std::string& unit) {
  if (unit == "m") return 1.0;
  if (unit == "cm") return 0.01;
  if (unit == "mm") return 0.001;
  return 0.0;
}

mesh::Mesh to_scan_frame(const mesh::Mesh& mesh, const Pose& pose) { return pose.apply(mesh); }

double nearest_scan_meters_per_unit(const std::string& model_unit, const Pose& pose) {
  const double implied = meters_per_unit(model_unit) / pose.scale;  // metres per scan unit
  double best = 1.0;
  for (const double u : {1.0, 0.01, 0.001, 0.0254}) {
    if (std::abs(std::log(implied / u)) < std::abs(std::log(implied / best))) best = u;
  }
  return best;
}

}  // namespace rmorph::fit
