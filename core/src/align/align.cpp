// Initial alignment of a scan to the reference, step 1 of Basso, Vetter & Blanz's algorithm (sec. 4):
// unit from the head's size, centroids and principal axes (PCA of the vertices), a fixed set of starting
// orientations, each refined by trimmed ICP (Chetverikov, Svirko, Stepanov & Krsek, "The Trimmed Iterative
// Closest Point algorithm", ICPR 2002) with the point-to-plane error of Chen & Medioni ("Object modelling by
// registration of multiple range images", 1992) plus a weak point-to-point term, linearised in a small
// rotation, translation and log-scale about the points' centroid and solved by Gauss–Newton; the best start
// by trimmed residual wins. Landmarks go through Umeyama (1991).
#include "rmorph/align/align.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <numeric>
#include <string>
#include <vector>

namespace rmorph::align {

namespace {

/// Observed finite vertices as float64 columns. Of a mesh with triangles, only vertices that a triangle
/// uses: stray vertices (unused ones a file carries, e.g. the missing vertices of a registered example
/// written to a format without a mask, often all at the origin) say nothing about the surface and would
/// pull the centroid, the axes and the size guess.
Eigen::Matrix3Xd observed_points(const mesh::Mesh& m) {
  std::vector<std::uint8_t> used(static_cast<std::size_t>(m.num_vertices()), m.num_triangles() == 0 ? 1 : 0);
  for (Eigen::Index t = 0; t < m.num_triangles(); ++t)
    for (int c = 0; c < 3; ++c) {
      const auto v = m.triangles(c, t);
      if (v >= 0 && v < m.num_vertices()) used[static_cast<std::size_t>(v)] = 1;
    }
  const auto take = [&](Eigen::Index i) {
    return used[static_cast<std::size_t>(i)] != 0 && m.is_valid(i) && m.positions.col(i).allFinite();
  };
  Eigen::Index count = 0;
  for (Eigen::Index i = 0; i < m.num_vertices(); ++i) count += take(i) ? 1 : 0;
  Eigen::Matrix3Xd p(3, count);
  Eigen::Index k = 0;
  for (Eigen::Index i = 0; i < m.num_vertices(); ++i) {
    if (take(i)) p.col(k++) = m.positions.col(i).cast<double>();
  }
  return p;
}

/// Centroid and principal axes (columns, decreasing variance, right-handed) of points.
void principal_axes(const Eigen::Matrix3Xd& p, Vector3d& centroid, Eigen::Matrix3d& axes) {
  centroid = p.rowwise().mean();
  const Eigen::Matrix3Xd c = p.colwise() - centroid;
  const Eigen::Matrix3d cov = c * c.transpose() / static_cast<double>(std::max<Eigen::Index>(1, p.cols()));
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  for (int k = 0; k < 3; ++k) axes.col(k) = eig.eigenvectors().col(2 - k);  // ascending → decreasing
  if (axes.determinant() < 0.0) axes.col(2) = -axes.col(2);
}

/// Value at quantile q of v (partially sorts a copy).
double quantile(std::vector<double> v, double q) {
  const auto k = static_cast<std::size_t>(std::clamp(q, 0.0, 1.0) * static_cast<double>(v.size() - 1));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

Eigen::Matrix3d yaw(double degrees) {
  return Eigen::AngleAxisd(degrees * std::numbers::pi / 180.0, Vector3d::UnitY()).toRotationMatrix();
}

Status check_unit_options(const UnitOptions& o, const char* what) {
  if (!(o.expected_size_m > 0.0) || !std::isfinite(o.expected_size_m)) {
    return invalid_argument(std::string(what) + " expected size must be > 0 metres");
  }
  if (o.units_per_metre && (!(*o.units_per_metre > 0.0) || !std::isfinite(*o.units_per_metre))) {
    return invalid_argument(std::string(what) + " units per metre must be > 0 and finite");
  }
  return ok_status();
}

}  // namespace

StatusOr<UnitGuess> guess_unit(const mesh::Mesh& mesh, const UnitOptions& options) {
  RMORPH_RETURN_IF_ERROR(check_unit_options(options, "unit guess:"));
  const Eigen::Matrix3Xd p = observed_points(mesh);
  if (p.cols() < 3) return invalid_argument("unit guess: fewer than 3 observed finite vertices");
  UnitGuess g;
  Vector3d centroid;
  Eigen::Matrix3d axes;
  principal_axes(p, centroid, axes);
  const Eigen::Matrix3Xd local = axes.transpose() * (p.colwise() - centroid);
  for (int k = 0; k < 3; ++k) {
    std::vector<double> v(static_cast<std::size_t>(local.cols()));
    for (Eigen::Index i = 0; i < local.cols(); ++i) v[static_cast<std::size_t>(i)] = local(k, i);
    g.size = std::max(g.size, quantile(v, 0.995) - quantile(v, 0.005));
  }
  if (options.units_per_metre) {
    g.units_per_metre = *options.units_per_metre;
    g.unit = "given";
    return g;
  }
  if (!(g.size > 0.0)) return invalid_argument("unit guess: the mesh has no extent");
  struct Candidate {
    const char* name;
    double factor;
  };
  constexpr std::array<Candidate, 4> kUnits{{{"m", 1.0}, {"inch", 1.0 / 0.0254}, {"cm", 100.0}, {"mm", 1000.0}}};
  double best = std::numeric_limits<double>::infinity();
  for (const Candidate& c : kUnits) {
    if (!options.allow_inch && c.factor != 1.0 && c.factor < 99.0) continue;
    const double d = std::abs(std::log(g.size / c.factor) - std::log(options.expected_size_m));
    if (d < best) {
      best = d;
      g.units_per_metre = c.factor;
      g.unit = c.name;
    }
  }
  return g;
}

namespace {

/// The checks of Aligner::create and Aligner::align on the options (the unit overrides included).
Status check_align_options(const AlignOptions& options) {
  const IcpOptions& o = options.icp;
  if (!(o.trim_fraction > 0.0 && o.trim_fraction <= 1.0)) return invalid_argument("align: trim fraction must be in (0, 1]");
  if (o.max_points < 10 || options.coarse_points < 10) {
    return invalid_argument("align: max points and coarse points must be at least 10");
  }
  if (o.max_iterations < 0 || options.coarse_iterations < 0 || options.screen_iterations < 0) {
    return invalid_argument("align: iterations must be >= 0");
  }
  if (options.survivors < 1) return invalid_argument("align: survivors must be >= 1");
  if (!(o.adaptive_gate >= 0.0) || !std::isfinite(o.adaptive_gate) || !(o.min_gate > 0.0) || !std::isfinite(o.min_gate)) {
    return invalid_argument("align: adaptive gate must be >= 0 and min gate > 0");
  }
  if (!(o.max_scale_change >= 1.0) || !std::isfinite(o.max_scale_change)) {
    return invalid_argument("align: max scale change must be >= 1");
  }
  if (!(o.max_distance > 0.0) || !(o.tolerance > 0.0) || !(options.overlap_distance > 0.0) ||
      !(o.point_weight >= 0.0) || !std::isfinite(o.point_weight)) {
    return invalid_argument("align: max distance, tolerance and overlap distance must be > 0, point weight >= 0");
  }
  RMORPH_RETURN_IF_ERROR(check_unit_options(options.scan_unit, "align: scan unit:"));
  RMORPH_RETURN_IF_ERROR(check_unit_options(options.reference_unit, "align: reference unit:"));
  return ok_status();
}

}  // namespace

StatusOr<Aligner> Aligner::create(const mesh::Mesh& reference, const AlignOptions& options) {
  RMORPH_RETURN_IF_ERROR(check_align_options(options));
  Aligner a;
  a.options_ = options;
  RMORPH_ASSIGN_OR_RETURN(auto index, mesh::SurfaceIndex::build(reference));
  a.index_.emplace(std::move(index));
  a.reference_ = reference;
  a.normals_ = mesh::vertex_normals(reference);
  a.face_normals_ = mesh::face_normals(reference);
  const Eigen::Matrix3Xd p = observed_points(reference);
  principal_axes(p, a.centroid_, a.axes_);
  a.diagonal_ = (p.rowwise().maxCoeff() - p.rowwise().minCoeff()).norm();
  RMORPH_ASSIGN_OR_RETURN(a.unit_, guess_unit(reference, options.reference_unit));
  return a;
}

double Aligner::trimmed_rms(const Eigen::Matrix3Xd& points, const Similarity& t) const {
  return trimmed_rms(options_.icp, points, t);
}

double Aligner::trimmed_rms(const IcpOptions& o, const Eigen::Matrix3Xd& points, const Similarity& t) const {
  const double dmax = o.max_distance * diagonal_;
  std::vector<double> d2(static_cast<std::size_t>(points.cols()));
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    const mesh::ClosestPoint cp = index_->closest(t.apply(Vector3d(points.col(i))), dmax);
    d2[static_cast<std::size_t>(i)] = cp.triangle < 0 ? dmax * dmax : cp.distance * cp.distance;
  }
  const std::size_t keep = std::max<std::size_t>(
      1, static_cast<std::size_t>(std::floor(o.trim_fraction * static_cast<double>(d2.size()))));
  std::nth_element(d2.begin(), d2.begin() + static_cast<std::ptrdiff_t>(keep - 1), d2.end());
  double s = 0.0;
  for (std::size_t i = 0; i < keep; ++i) s += d2[i];
  return std::sqrt(s / static_cast<double>(keep));
}

StatusOr<IcpResult> Aligner::refine(const Eigen::Matrix3Xd& points, const Similarity& start, int iterations,
                                    double scale_lo, double scale_hi, const CancelToken* cancel, double gate) const {
  return refine(options_.icp, points, start, iterations, scale_lo, scale_hi, cancel, gate);
}

StatusOr<IcpResult> Aligner::refine(const IcpOptions& o, const Eigen::Matrix3Xd& points, const Similarity& start,
                                    int iterations, double scale_lo, double scale_hi, const CancelToken* cancel,
                                    double gate) const {
  const double dmax = o.max_distance * diagonal_;
  const double gmin = std::min(dmax, o.min_gate * diagonal_);
  gate = gate > 0.0 ? std::clamp(gate, gmin, dmax) : dmax;
  const Eigen::Index m = points.cols();
  IcpResult res;
  res.transform = start;
  struct Pair {
    Vector3d y, q, n;
    double d2;
  };
  std::vector<Pair> pairs;
  pairs.reserve(static_cast<std::size_t>(m));
  std::vector<double> d2s;
  const double wp = o.point_weight;
  for (int it = 0; it < iterations; ++it) {
    if (is_cancelled(cancel)) return cancelled();
    const Similarity& t = res.transform;
    pairs.clear();
    for (Eigen::Index i = 0; i < m; ++i) {
      const Vector3d y = t.apply(Vector3d(points.col(i)));
      const mesh::ClosestPoint cp = index_->closest(y, gate);
      if (cp.triangle < 0) continue;
      Vector3d n = Vector3d::Zero();
      for (int k = 0; k < 3; ++k) n += cp.barycentric[k] * normals_.col(reference_.triangles(k, cp.triangle)).cast<double>();
      if (!(n.norm() > 1e-12)) n = face_normals_.col(cp.triangle).cast<double>();
      if (!(n.norm() > 1e-12)) continue;
      pairs.push_back({y, cp.point, n.normalized(), cp.distance * cp.distance});
    }
    // Trim: keep the trim_fraction of all m samples that pair nearest (unpaired ones count as farthest).
    const std::size_t keep = std::min(pairs.size(), static_cast<std::size_t>(std::ceil(o.trim_fraction * static_cast<double>(m))));
    if (keep < 7) break;
    std::nth_element(pairs.begin(), pairs.begin() + static_cast<std::ptrdiff_t>(keep - 1), pairs.end(),
                     [](const Pair& a, const Pair& b) { return a.d2 < b.d2; });
    // The next step searches within adaptive_gate × this step's trim distance (the step moves points by
    // far less than that once it is near; a point beyond it would be trimmed).
    if (o.adaptive_gate > 0.0) gate = std::clamp(o.adaptive_gate * std::sqrt(pairs[keep - 1].d2), gmin, dmax);
    Vector3d c = Vector3d::Zero();
    for (std::size_t i = 0; i < keep; ++i) c += pairs[i].y;
    c /= static_cast<double>(keep);
    // Unknowns ξ = (ω, τ, σ): y' = c + (1 + σ)(I + [ω]×)(y − c) + τ, linearised.
    Eigen::Matrix<double, 7, 7> jtj = Eigen::Matrix<double, 7, 7>::Zero();
    Eigen::Matrix<double, 7, 1> jte = Eigen::Matrix<double, 7, 1>::Zero();
    double spread = 0.0;
    for (std::size_t i = 0; i < keep; ++i) {
      const Pair& p = pairs[i];
      const Vector3d u = p.y - c;
      spread += u.squaredNorm();
      Eigen::Matrix<double, 1, 7> row;
      row << u.cross(p.n).transpose(), p.n.transpose(), p.n.dot(u);
      const double e = p.n.dot(p.y - p.q);
      jtj += row.transpose() * row;
      jte += row.transpose() * e;
      if (wp > 0.0) {
        Eigen::Matrix<double, 3, 7> j;
        j.block<3, 3>(0, 0) << 0, u.z(), -u.y(), -u.z(), 0, u.x(), u.y(), -u.x(), 0;  // ω × u = −[u]× ω
        j.block<3, 3>(0, 3).setIdentity();
        j.col(6) = u;
        jtj += wp * j.transpose() * j;
        jte += wp * j.transpose() * (p.y - p.q);
      }
    }
    spread /= static_cast<double>(keep);
    // Levenberg damping, tiny against the data terms; the scale row is fixed when not estimated.
    for (int k = 0; k < 7; ++k) jtj(k, k) += 1e-9 * (k < 3 || k == 6 ? spread : 1.0) * static_cast<double>(keep);
    if (!o.estimate_scale) {
      jtj.row(6).setZero();
      jtj.col(6).setZero();
      jtj(6, 6) = 1.0;
      jte[6] = 0.0;
    }
    const Eigen::Matrix<double, 7, 1> xi = jtj.ldlt().solve(-jte);
    if (!xi.allFinite()) break;
    const Vector3d w = xi.head<3>(), tau = xi.segment<3>(3);
    Similarity inc;
    const double angle = w.norm();
    inc.rotation = angle > 0.0 ? Eigen::AngleAxisd(angle, w / angle).toRotationMatrix() : Eigen::Matrix3d::Identity();
    const double s_new = std::clamp(t.scale * std::exp(xi[6]), scale_lo, scale_hi);
    inc.scale = s_new / t.scale;
    inc.translation = c + tau - inc.scale * (inc.rotation * c);
    // How far the step moves the trimmed points (RMS).
    double move = 0.0;
    for (std::size_t i = 0; i < keep; ++i) move += (inc.apply(pairs[i].y) - pairs[i].y).squaredNorm();
    move = std::sqrt(move / static_cast<double>(keep));
    res.transform = inc * t;
    res.iterations = it + 1;
    if (move < o.tolerance * diagonal_) {
      res.converged = true;
      break;
    }
  }
  res.rms = trimmed_rms(o, points, res.transform);
  res.gate = gate;
  return res;
}

StatusOr<AlignReport> Aligner::align(const mesh::Mesh& scan, ProgressSink* progress, const CancelToken* cancel) const {
  return align(scan, options_, progress, cancel);
}

StatusOr<AlignReport> Aligner::align(const mesh::Mesh& scan, const AlignOptions& options, ProgressSink* progress,
                                     const CancelToken* cancel) const {
  RMORPH_RETURN_IF_ERROR(check_align_options(options));
  const IcpOptions& icp = options.icp;
  const Eigen::Matrix3Xd all = observed_points(scan);
  if (all.cols() < 10) return invalid_argument("align: the scan has fewer than 10 observed finite vertices");
  AlignReport rep;
  rep.reference_unit = unit_;
  RMORPH_ASSIGN_OR_RETURN(rep.scan_unit, guess_unit(scan, options.scan_unit));
  // Samples: evenly spaced over the observed vertices.
  const Eigen::Index m = std::min<Eigen::Index>(all.cols(), icp.max_points);
  Eigen::Matrix3Xd pts(3, m);
  for (Eigen::Index k = 0; k < m; ++k) pts.col(k) = all.col(k * all.cols() / m);
  const Eigen::Index mc = std::min<Eigen::Index>(m, options.coarse_points);
  Eigen::Matrix3Xd coarse_pts(3, mc);
  for (Eigen::Index k = 0; k < mc; ++k) coarse_pts.col(k) = pts.col(k * m / mc);

  const double s0 = unit_.units_per_metre / rep.scan_unit.units_per_metre;
  const double lo = s0 / icp.max_scale_change, hi = s0 * icp.max_scale_change;
  Vector3d c_scan;
  Eigen::Matrix3d axes_scan;
  principal_axes(all, c_scan, axes_scan);

  std::vector<Similarity> starts;
  auto centred = [&](const Eigen::Matrix3d& r) {  // x ↦ s₀ R (x − c_scan) + c_ref
    Similarity s;
    s.scale = s0;
    s.rotation = r;
    s.translation = centroid_ - s0 * (r * c_scan);
    return s;
  };
  if (options.landmarks) {
    const Landmarks& l = *options.landmarks;
    RMORPH_ASSIGN_OR_RETURN(Similarity s, umeyama(l.scan, l.reference, l.weights, {icp.estimate_scale}));
    starts.push_back(s);
    rep.start_names.emplace_back("landmarks");
  } else {
    for (double deg : {0.0, 90.0, 180.0, 270.0}) {
      starts.push_back(centred(yaw(deg)));
      rep.start_names.push_back(deg == 0.0 ? "identity" : "yaw " + std::to_string(static_cast<int>(deg)));
    }
    const std::array<Vector3d, 4> flips{Vector3d(1, 1, 1), Vector3d(-1, -1, 1), Vector3d(-1, 1, -1), Vector3d(1, -1, -1)};
    const std::array<const char*, 4> names{"pca", "pca flip xy", "pca flip xz", "pca flip yz"};
    for (int k = 0; k < 4; ++k) {
      starts.push_back(centred(axes_ * flips[static_cast<std::size_t>(k)].asDiagonal() * axes_scan.transpose()));
      rep.start_names.emplace_back(names[static_cast<std::size_t>(k)]);
    }
  }
  const double slo = options.landmarks ? starts[0].scale / icp.max_scale_change : lo;
  const double shi = options.landmarks ? starts[0].scale * icp.max_scale_change : hi;
  const bool refine_all = !options.landmarks || options.refine_landmarks;
  const int coarse = refine_all ? options.coarse_iterations : 0;

  // Successive halving: every start is screened with a few iterations, the best few continue.
  const int screen = std::min(coarse, options.screen_iterations);
  const std::size_t keep = std::min(starts.size(), static_cast<std::size_t>(options.survivors));
  const double total = static_cast<double>(starts.size() + keep) + 1.0;
  std::vector<IcpResult> results;
  for (std::size_t k = 0; k < starts.size(); ++k) {
    report_progress(progress, "align", static_cast<double>(k) / total, rep.start_names[k]);
    RMORPH_ASSIGN_OR_RETURN(IcpResult r, refine(icp, coarse_pts, starts[k], screen, slo, shi, cancel, 0.0));
    rep.start_rms.push_back(r.rms);
    results.push_back(r);
  }
  std::vector<std::size_t> order(starts.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return results[a].rms < results[b].rms; });
  for (std::size_t i = 0; i < keep; ++i) {
    const std::size_t k = order[i];
    rep.survivors.push_back(static_cast<int>(k));
    report_progress(progress, "align", static_cast<double>(starts.size() + i) / total, rep.start_names[k]);
    if (coarse > screen) {
      RMORPH_ASSIGN_OR_RETURN(IcpResult r, refine(icp, coarse_pts, results[k].transform, coarse - screen, slo, shi, cancel,
                                                  results[k].gate));
      r.iterations += results[k].iterations;
      results[k] = r;
    }
  }
  std::size_t best = order[0];
  for (std::size_t i = 1; i < keep; ++i) {
    if (results[order[i]].rms < results[best].rms) best = order[i];
  }
  report_progress(progress, "align", (total - 1.0) / total, "refining " + rep.start_names[best]);
  IcpResult fin = results[best];
  fin.rms = trimmed_rms(icp, pts, fin.transform);
  if (refine_all) {
    RMORPH_ASSIGN_OR_RETURN(fin, refine(icp, pts, results[best].transform, icp.max_iterations, slo, shi, cancel,
                                        results[best].gate));
    fin.iterations += results[best].iterations;
  }
  rep.transform = fin.transform;
  rep.rms = fin.rms;
  rep.iterations = fin.iterations;
  rep.converged = fin.converged;
  rep.start = static_cast<int>(best);
  const double od = options.overlap_distance * diagonal_;
  Eigen::Index near = 0;
  for (Eigen::Index i = 0; i < m; ++i) {
    near += index_->closest(fin.transform.apply(Vector3d(pts.col(i))), od).triangle >= 0;
  }
  rep.overlap = static_cast<double>(near) / static_cast<double>(m);
  report_progress(progress, "align", 1.0);
  return rep;
}

StatusOr<AlignReport> align_to_reference(const mesh::Mesh& scan, const mesh::Mesh& reference, const AlignOptions& options,
                                         ProgressSink* progress, const CancelToken* cancel) {
  RMORPH_ASSIGN_OR_RETURN(Aligner a, Aligner::create(reference, options));
  return a.align(scan, progress, cancel);
}

}  // namespace rmorph::align
