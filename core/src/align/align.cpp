// Initial alignment of a scan to the reference, step 1 of Basso, Vetter & Blanz's algorithm (sec. 4):
// unit from the head's size, centroids and principal axes (PCA of the vertices), a fixed set of starting
// orientations, each refined by trimmed ICP (Chetverikov, Svirko, Stepanov & Krsek, "The Trimmed Iterative
// Closest Point algorithm", ICPR 2002) with the point-to-plane error of Chen & Medioni ("Object modelling by
// registration of multiple range images", 1992) plus a weak point-to-point term, linearised in a small
// rotation, translation and log-scale about the points' centroid and solved by Gauss–Newton; the best start
// by trimmed residual plus the reference's cover wins (align.hpp). Landmarks go through Umeyama (1991).
#include "rmorph/align/align.hpp"

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <numbers>
#include <numeric>
#include <string>
#include <thread>
#include <unordered_map>
#include <utility>
#include <vector>

#include "rmorph/common/threads.hpp"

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

/// The columns of p at which keep(column) holds, in order.
template <typename Keep>
Eigen::Matrix3Xd columns_where(const Eigen::Matrix3Xd& p, const Keep& keep) {
  std::vector<Eigen::Index> in;
  for (Eigen::Index i = 0; i < p.cols(); ++i)
    if (keep(Vector3d(p.col(i)))) in.push_back(i);
  Eigen::Matrix3Xd out(3, static_cast<Eigen::Index>(in.size()));
  for (std::size_t i = 0; i < in.size(); ++i) out.col(static_cast<Eigen::Index>(i)) = p.col(in[i]);
  return out;
}

/// Points hashed into a uniform grid of cubic cells: "the nearest point within d of q" for d ≤ the cell
/// size, by the at most 8 cells the ball meets (cell keys packed 21 bits per axis; collisions only cost time).
class PointGrid {
 public:
  PointGrid(const Eigen::Matrix3Xd& points, double cell) : points_(points), cell_(cell) {
    origin_ = points.cols() > 0 ? Vector3d(points.rowwise().minCoeff()) : Vector3d::Zero();
    std::vector<std::pair<std::uint64_t, Eigen::Index>> keyed;
    keyed.reserve(static_cast<std::size_t>(points.cols()));
    for (Eigen::Index i = 0; i < points.cols(); ++i) keyed.emplace_back(key(cell_of(points.col(i))), i);
    std::sort(keyed.begin(), keyed.end());
    order_.reserve(keyed.size());
    for (std::size_t i = 0; i < keyed.size(); ++i) {
      if (i == 0 || keyed[i].first != keyed[i - 1].first) cells_[keyed[i].first] = {order_.size(), order_.size()};
      order_.push_back(keyed[i].second);
      cells_[keyed[i].first].second = order_.size();
    }
  }
  /// The distance from q to its nearest point if that is below d (≤ the cell size), else d.
  [[nodiscard]] double nearest_within(const Vector3d& q, double d) const {
    if (!q.allFinite()) return d;
    double best = d * d;
    // The ball of radius d ≤ cell meets at most two cells per axis.
    const Eigen::Array3d lo = cell_of(q - Vector3d::Constant(d)), hi = cell_of(q + Vector3d::Constant(d));
    for (double z = lo[2]; z <= hi[2]; ++z)
      for (double y = lo[1]; y <= hi[1]; ++y)
        for (double x = lo[0]; x <= hi[0]; ++x) {
          const auto it = cells_.find(key(Eigen::Array3d(x, y, z)));
          if (it == cells_.end()) continue;
          for (std::size_t j = it->second.first; j < it->second.second; ++j)
            best = std::min(best, (points_.col(order_[j]) - q).squaredNorm());
        }
    return std::sqrt(best);
  }

 private:
  [[nodiscard]] Eigen::Array3d cell_of(const Vector3d& p) const { return ((p - origin_) / cell_).array().floor(); }
  static std::uint64_t key(const Eigen::Array3d& c) {
    std::uint64_t k = 0;
    for (int a = 0; a < 3; ++a) {
      const double v = std::clamp(c[a] + 1.0, 0.0, double((1 << 21) - 1));  // +1: the cell below 0 is valid
      k = (k << 21) | static_cast<std::uint64_t>(v);
    }
    return k;
  }
  const Eigen::Matrix3Xd& points_;
  double cell_;
  Vector3d origin_;
  std::vector<Eigen::Index> order_;  // point indices grouped by cell
  std::unordered_map<std::uint64_t, std::pair<std::size_t, std::size_t>> cells_;  // cell → range in order_
};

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
  if (options.prescreen_iterations < 0 || options.prescreen_keep < 1) {
    return invalid_argument("align: prescreen iterations must be >= 0 and prescreen keep >= 1");
  }
  if (options.threads < 0) return invalid_argument("align: threads must be >= 0 (0: the machine's cores)");
  if (!(o.adaptive_gate >= 0.0) || !std::isfinite(o.adaptive_gate) || !(o.min_gate > 0.0) || !std::isfinite(o.min_gate)) {
    return invalid_argument("align: adaptive gate must be >= 0 and min gate > 0");
  }
  if (!(o.first_radius >= 0.0) || !std::isfinite(o.first_radius)) {
    return invalid_argument("align: first radius must be >= 0 and finite");
  }
  if (!(o.max_scale_change >= 1.0) || !std::isfinite(o.max_scale_change)) {
    return invalid_argument("align: max scale change must be >= 1");
  }
  if (!(o.max_distance > 0.0) || !(o.tolerance > 0.0) || !(options.overlap_distance > 0.0) ||
      !(o.point_weight >= 0.0) || !std::isfinite(o.point_weight)) {
    return invalid_argument("align: max distance, tolerance and overlap distance must be > 0, point weight >= 0");
  }
  if (!(options.region_size_ratio >= 0.0) || !std::isfinite(options.region_size_ratio) || options.max_regions < 1 ||
      !(options.region_spacing > 0.0) || !std::isfinite(options.region_spacing) || options.region_coarse_points < 10 ||
      !std::isfinite(options.region_margin) || !(options.scale_search_cover >= 0.0) ||
      !(options.scale_search_overlap >= 0.0) || !std::isfinite(options.scale_search_overlap) ||
      !(options.scale_search_ratio > 0.0) || !std::isfinite(options.scale_search_ratio)) {
    return invalid_argument("align: region size ratio must be >= 0, max regions >= 1, region spacing > 0, region "
                            "coarse points >= 10, region margin finite, scale search cover >= 0, overlap >= 0 and ratio > 0");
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
  a.reference_points_ = p;
  a.diagonal_ = (p.rowwise().maxCoeff() - p.rowwise().minCoeff()).norm();
  RMORPH_ASSIGN_OR_RETURN(a.unit_, guess_unit(reference, options.reference_unit));
  return a;
}

double Aligner::trimmed_rms(const Eigen::Matrix3Xd& points, const Similarity& t, double radius) const {
  return trimmed_rms(options_.icp, points, t, radius);
}

double Aligner::trimmed_rms(const IcpOptions& o, const Eigen::Matrix3Xd& points, const Similarity& t,
                            double radius) const {
  const double dmax = o.max_distance * diagonal_;
  const auto n = static_cast<std::size_t>(points.cols());
  const std::size_t keep = std::max<std::size_t>(1, static_cast<std::size_t>(std::floor(o.trim_fraction * static_cast<double>(n))));
  // The mean of the `keep` smallest squared distances, a pair farther than dmax counted at dmax. Searched
  // first within `radius` (ICP's last gate, far below dmax once it is near, where a far query is cheap to
  // reject); only if fewer than `keep` points lie within it are the others searched to dmax. Either way the
  // `keep` smallest are the same numbers, summed in ascending order, so the radius changes only the cost.
  const double r = radius > 0.0 && radius < dmax ? radius : dmax;
  std::vector<double> d2(n);
  std::size_t found = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const mesh::ClosestPoint cp = index_->closest(t.apply(Vector3d(points.col(static_cast<Eigen::Index>(i)))), r);
    found += cp.triangle >= 0;
    d2[i] = cp.triangle < 0 ? std::numeric_limits<double>::infinity() : cp.distance * cp.distance;
  }
  // With `keep` found, the others (+inf) are farther than all of them and not among the kept.
  for (std::size_t i = 0; i < n && found < keep; ++i) {
    if (!std::isinf(d2[i])) continue;
    const mesh::ClosestPoint cp =
        r < dmax ? index_->closest(t.apply(Vector3d(points.col(static_cast<Eigen::Index>(i)))), dmax) : mesh::ClosestPoint{};
    d2[i] = cp.triangle < 0 ? dmax * dmax : cp.distance * cp.distance;
  }
  std::nth_element(d2.begin(), d2.begin() + static_cast<std::ptrdiff_t>(keep - 1), d2.end());
  std::sort(d2.begin(), d2.begin() + static_cast<std::ptrdiff_t>(keep));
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
                                    double gate, int threads) const {
  const double dmax = o.max_distance * diagonal_;
  const double gmin = std::min(dmax, o.min_gate * diagonal_);
  gate = gate > 0.0 ? std::clamp(gate, gmin, dmax) : dmax;
  const Eigen::Index m = points.cols();
  IcpResult res;
  res.transform = start;
  struct Pair {
    Vector3d y, q, n;
    double d2;
    Eigen::Index sample;
  };
  std::vector<Pair> pairs(static_cast<std::size_t>(m));
  // Each sample's state in a step: paired, not within the radius searched (to search again within the
  // gate), or found but with no usable normal.
  enum : std::uint8_t { kUnusable = 0, kPaired = 1, kBeyond = 2 };
  std::vector<std::uint8_t> paired(static_cast<std::size_t>(m));
  const double wp = o.point_weight;
  // Each step keeps the `want` nearest pairs within the gate (by distance, then sample index: a unique
  // set). They are searched first within first_radius × the last step's trim distance when that is below
  // the gate; if `want` are found there, the nearest `want` are all among them (the others are farther),
  // else the samples not found are searched again within the gate. The kept pairs are summed in sample
  // order, so the step is the same with or without the first search, on any thread count (every sample is
  // matched alone, in blocks of 256 on `threads` workers).
  const auto want = static_cast<std::size_t>(std::ceil(o.trim_fraction * static_cast<double>(m)));
  constexpr Eigen::Index kBlock = 256;
  const int blocks = static_cast<int>((m + kBlock - 1) / kBlock);
  double trim_distance = std::numeric_limits<double>::infinity();  // of the last step
  for (int it = 0; it < iterations; ++it) {
    if (is_cancelled(cancel)) return cancelled();
    const Similarity& t = res.transform;
    pairs.resize(static_cast<std::size_t>(m));
    const auto match = [&](double radius, bool all) {
      parallel_for(blocks, threads, [&](int b) {
        for (Eigen::Index i = b * kBlock; i < std::min(m, (b + 1) * kBlock); ++i) {
          const auto u = static_cast<std::size_t>(i);
          if (!all && paired[u] != kBeyond) continue;
          paired[u] = kUnusable;
          const Vector3d y = t.apply(Vector3d(points.col(i)));
          const mesh::ClosestPoint cp = index_->closest(y, radius);
          if (cp.triangle < 0) {
            paired[u] = kBeyond;
            continue;
          }
          Vector3d n = Vector3d::Zero();
          for (int k = 0; k < 3; ++k) n += cp.barycentric[k] * normals_.col(reference_.triangles(k, cp.triangle)).cast<double>();
          if (!(n.norm() > 1e-12)) n = face_normals_.col(cp.triangle).cast<double>();
          if (!(n.norm() > 1e-12)) continue;
          pairs[u] = {y, cp.point, n.normalized(), cp.distance * cp.distance, i};
          paired[u] = kPaired;
        }
      });
    };
    const double first = o.first_radius > 0.0 ? o.first_radius * trim_distance : gate;
    if (first < gate) {
      match(first, true);
      const auto found = static_cast<std::size_t>(std::count(paired.begin(), paired.end(), std::uint8_t{kPaired}));
      if (found < want) match(gate, false);
    } else {
      match(gate, true);
    }
    std::size_t np = 0;
    for (std::size_t i = 0; i < pairs.size(); ++i) {
      if (paired[i] == kPaired) pairs[np++] = pairs[i];
    }
    pairs.resize(np);
    // Trim: keep the trim_fraction of all m samples that pair nearest (unpaired ones count as farthest).
    const std::size_t keep = std::min(pairs.size(), want);
    if (keep < 7) break;
    const auto nearer = [](const Pair& a, const Pair& b) { return a.d2 < b.d2 || (a.d2 == b.d2 && a.sample < b.sample); };
    std::nth_element(pairs.begin(), pairs.begin() + static_cast<std::ptrdiff_t>(keep - 1), pairs.end(), nearer);
    trim_distance = std::sqrt(pairs[keep - 1].d2);
    pairs.resize(keep);
    std::sort(pairs.begin(), pairs.end(), [](const Pair& a, const Pair& b) { return a.sample < b.sample; });
    // The next step searches within adaptive_gate × this step's trim distance (the step moves points by
    // far less than that once it is near; a point beyond it would be trimmed).
    if (o.adaptive_gate > 0.0) gate = std::clamp(o.adaptive_gate * trim_distance, gmin, dmax);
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
  res.rms = trimmed_rms(o, points, res.transform, gate);
  res.gate = gate;
  return res;
}

StatusOr<AlignReport> Aligner::align(const mesh::Mesh& scan, ProgressSink* progress, const CancelToken* cancel) const {
  return align(scan, options_, progress, cancel);
}

namespace {

/// The 24 rotations that map the coordinate axes onto themselves (the cube's rotation group): a scan's
/// "up" along ±X, ±Y or ±Z, each with four turns about it. Names: "identity", "yaw 90" … for +Y up (most
/// scanners), "up +Z yaw 0" … for the others. Each maps the scan's up axis onto +Y.
std::vector<std::pair<Eigen::Matrix3d, std::string>> axis_rotations() {
  std::vector<std::pair<Eigen::Matrix3d, std::string>> out;
  const std::array<std::pair<Vector3d, const char*>, 6> ups{{{Vector3d::UnitY(), "+Y"}, {Vector3d::UnitZ(), "+Z"},
                                                             {-Vector3d::UnitZ(), "-Z"}, {Vector3d::UnitX(), "+X"},
                                                             {-Vector3d::UnitX(), "-X"}, {-Vector3d::UnitY(), "-Y"}}};
  for (const auto& [up, name] : ups) {
    // A rotation taking `up` to +Y (a half turn about Z for −Y).
    Eigen::Matrix3d to_y = Eigen::Quaterniond::FromTwoVectors(up, Vector3d::UnitY()).toRotationMatrix();
    if (up.y() < -0.5) to_y = Eigen::AngleAxisd(std::numbers::pi, Vector3d::UnitZ()).toRotationMatrix();
    for (const double deg : {0.0, 90.0, 180.0, 270.0}) {
      const bool plain = up.y() > 0.5;
      const std::string yaw_name = deg == 0.0 && plain ? "identity" : "yaw " + std::to_string(static_cast<int>(deg));
      out.emplace_back(yaw(deg) * to_y, plain ? yaw_name : std::string("up ") + name + " " + yaw_name);
    }
  }
  return out;
}

}  // namespace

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
  Vector3d c_scan;
  Eigen::Matrix3d axes_scan;
  principal_axes(all, c_scan, axes_scan);
  const bool refine_all = !options.landmarks || options.refine_landmarks;
  // Workers for the screening (one start each) and for the single ICP runs after it (one block of samples
  // each); see refine.
  const int workers = thread_count(options.threads);
  const int coarse = refine_all ? options.coarse_iterations : 0;
  const double od = options.overlap_distance * diagonal_;
  // At most 200,000 of the scan's points, evenly over the vertex list, for the chamfer measure below:
  // about 1.6 mm apart on a 0.5 m² body, far below od (6 mm on a 0.3 m face), so a 5-million-vertex scan
  // costs no more than a 200,000 one.
  const Eigen::Index ng = std::min<Eigen::Index>(all.cols(), 200000);
  Eigen::Matrix3Xd dense(3, ng);
  for (Eigen::Index k = 0; k < ng; ++k) dense.col(k) = all.col(k * all.cols() / ng);

  // One search at the starting scale s0 (reference units per scan unit), scale bounded to
  // [s0 / max_scale_change, s0 · max_scale_change]; progress from p0 to p1.
  struct Attempt {
    IcpResult fin;
    int start = 0;
    std::vector<std::string> names;
    std::vector<double> rms;
    std::vector<int> survivors;
    double uncovered = 1.0;  ///< the truncated chamfer distance reference → scan of `fin` (see below)
  };
  const auto attempt = [&](double s0, double p0, double p1) -> StatusOr<Attempt> {
    const double lo = s0 / icp.max_scale_change, hi = s0 * icp.max_scale_change;
    auto centred = [&](const Eigen::Matrix3d& r, const Vector3d& c) {  // x ↦ s₀ R (x − c) + c_ref
      Similarity s;
      s.scale = s0;
      s.rotation = r;
      s.translation = centroid_ - s0 * (r * c);
      return s;
    };
    // The starts of one point set (its centroid c and principal axes): the rotations in `rotations`, then
    // the point set's principal axes onto the reference's with the four sign patterns of det +1.
    auto starts_of = [&](const Vector3d& c, const Eigen::Matrix3d& axes, const std::string& prefix,
                         const std::vector<std::pair<Eigen::Matrix3d, std::string>>& rotations,
                         std::vector<Similarity>* starts, std::vector<std::string>* names) {
      for (const auto& [r, name] : rotations) {
        starts->push_back(centred(r, c));
        names->push_back(prefix + name);
      }
      const std::array<Vector3d, 4> flips{Vector3d(1, 1, 1), Vector3d(-1, -1, 1), Vector3d(-1, 1, -1), Vector3d(1, -1, -1)};
      const std::array<const char*, 4> flip_names{"pca", "pca flip xy", "pca flip xz", "pca flip yz"};
      for (int k = 0; k < 4; ++k) {
        starts->push_back(centred(axes_ * flips[static_cast<std::size_t>(k)].asDiagonal() * axes.transpose(), c));
        names->push_back(prefix + flip_names[static_cast<std::size_t>(k)]);
      }
    };
    std::vector<std::pair<Eigen::Matrix3d, std::string>> yaws;
    for (const double deg : {0.0, 90.0, 180.0, 270.0}) {
      yaws.emplace_back(yaw(deg), deg == 0.0 ? "identity" : "yaw " + std::to_string(static_cast<int>(deg)));
    }

    Attempt out;
    std::vector<Similarity> starts;
    if (options.landmarks) {
      const Landmarks& l = *options.landmarks;
      RMORPH_ASSIGN_OR_RETURN(Similarity s, umeyama(l.scan, l.reference, l.weights, {icp.estimate_scale}));
      starts.push_back(s);
      out.names.emplace_back("landmarks");
    } else {
      // The whole scan in any axes: the 24 axis rotations (a scan facing +X, lying Z-up, …), then PCA.
      starts_of(c_scan, axes_scan, "", axis_rotations(), &starts, &out.names);
    }
    const double slo = options.landmarks ? starts[0].scale / icp.max_scale_change : lo;
    const double shi = options.landmarks ? starts[0].scale * icp.max_scale_change : hi;

    // A scan much larger than the reference (a head-and-shoulders capture, a scanner's table or backdrop
    // with the face) is searched region by region too: the whole scan's centroid and axes are then the
    // body's, and its trimmed ICP (scan → reference, keeping trim_fraction of the scan's points) would
    // squeeze the body into the face.
    const bool regions = !options.landmarks && options.region_size_ratio > 0.0 &&
                         rep.scan_unit.size * s0 > options.region_size_ratio * unit_.size;
    const double total = regions ? 4.0 : 1.0;  // progress: the whole scan, then the regions
    const auto at_fraction = [&](double f) { return p0 + (p1 - p0) * f / total; };

    // Successive halving over `cand`: every start is screened with a few iterations on `coarse_set`, the
    // `survivors` best (by `rank`, smaller first) continue to coarse_iterations, the best of those by rank
    // is refined on `fine_set`. Fills the starts' screening RMS and the survivors' indices.
    struct Search {
      std::size_t best = 0;
      IcpResult fin;
      std::vector<double> start_rms;
      std::vector<int> survivors;
    };
    auto search = [&](const std::vector<Similarity>& cand, const std::vector<const Eigen::Matrix3Xd*>& coarse_set,
                      const std::vector<const Eigen::Matrix3Xd*>& fine_set, const std::vector<std::string>& names,
                      const auto& rank, double q0, double q1) -> StatusOr<Search> {
      Search res;
      const int screen = std::min(coarse, options.screen_iterations);
      const std::size_t keep = std::min(cand.size(), static_cast<std::size_t>(options.survivors));
      const double steps = static_cast<double>(cand.size() + keep) + 1.0;
      const auto at = [&](double k) { return at_fraction(q0 + (q1 - q0) * k / steps); };
      // The screening of each start is independent: on options.threads workers, each writing its own
      // slot, so the result does not depend on the thread count or the order the starts finish in.
      // Progress is reported from the calling thread only (a sink need not be thread-safe).
      std::vector<IcpResult> results(cand.size());
      std::vector<double> score(cand.size());
      std::vector<Status> errors(cand.size());
      res.start_rms.resize(cand.size());
      std::atomic<int> screened{0};
      const std::thread::id caller = std::this_thread::get_id();
      // Screening in two rounds when there are many starts: all of them get prescreen_iterations, the
      // prescreen_keep best by `rank` continue to `screen` (from where they stopped, with their gate, so
      // they end as if screened in one go); the others keep their first round's RMS and rank.
      const int first = options.prescreen_iterations > 0 && options.prescreen_iterations < screen &&
                                cand.size() > static_cast<std::size_t>(options.prescreen_keep)
                            ? options.prescreen_iterations
                            : screen;
      std::vector<std::size_t> pool(cand.size());
      std::iota(pool.begin(), pool.end(), std::size_t{0});
      const auto screen_round = [&](const std::vector<std::size_t>& which, int iterations, bool resume) {
        parallel_for(static_cast<int>(which.size()), workers, [&](int wi) {
          const std::size_t k = which[static_cast<std::size_t>(wi)];
          if (std::this_thread::get_id() == caller) report_progress(progress, "align", at(screened.load()), names[k]);
          auto r = resume ? refine(icp, *coarse_set[k], results[k].transform, iterations, slo, shi, cancel, results[k].gate)
                          : refine(icp, *coarse_set[k], cand[k], iterations, slo, shi, cancel, 0.0);
          if (r.ok()) {
            if (resume) r->iterations += results[k].iterations;
            res.start_rms[k] = r->rms;
            score[k] = rank(*r);
            results[k] = *r;
          } else {
            errors[k] = r.status();
          }
          if (!resume) ++screened;
        });
      };
      screen_round(pool, first, false);
      for (const Status& e : errors) RMORPH_RETURN_IF_ERROR(e);
      if (first < screen) {
        std::stable_sort(pool.begin(), pool.end(), [&](std::size_t a, std::size_t b) { return score[a] < score[b]; });
        pool.resize(std::max(static_cast<std::size_t>(options.prescreen_keep), keep));
        screen_round(pool, screen - first, true);
        for (const Status& e : errors) RMORPH_RETURN_IF_ERROR(e);
      }
      std::vector<std::size_t> order = pool;
      std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return score[a] < score[b]; });
      for (std::size_t i = 0; i < keep; ++i) {
        const std::size_t k = order[i];
        res.survivors.push_back(static_cast<int>(k));
        report_progress(progress, "align", at(static_cast<double>(cand.size() + i)), names[k]);
        if (coarse > screen) {
          RMORPH_ASSIGN_OR_RETURN(IcpResult r, refine(icp, *coarse_set[k], results[k].transform, coarse - screen, slo,
                                                      shi, cancel, results[k].gate, workers));
          r.iterations += results[k].iterations;
          results[k] = r;
          score[k] = rank(r);
        }
      }
      res.best = order[0];
      for (std::size_t i = 1; i < keep; ++i) {
        if (score[order[i]] < score[res.best]) res.best = order[i];
      }
      report_progress(progress, "align", at(steps - 1.0), "refining " + names[res.best]);
      const Eigen::Matrix3Xd& fine = *fine_set[res.best];
      res.fin = results[res.best];
      res.fin.rms = trimmed_rms(icp, fine, res.fin.transform, res.fin.gate);
      if (refine_all) {
        RMORPH_ASSIGN_OR_RETURN(res.fin, refine(icp, fine, results[res.best].transform, icp.max_iterations, slo, shi,
                                                cancel, results[res.best].gate, workers));
        res.fin.iterations += results[res.best].iterations;
      }
      return res;
    };

    // How well the scan covers the reference under t, in the reference → scan direction (blind to scan
    // parts the reference lacks): the truncated chamfer distance, the mean over reference samples of
    // min(d, od)² / od², d the distance to the nearest scan point and od the overlap distance; 0 for a
    // perfect cover, 1 for none. Scan points go into a uniform grid of cells as large as od can be in
    // scan units.
    PointGrid grid(dense, od * icp.max_scale_change / s0);
    const auto uncovered = [&](const Similarity& t, Eigen::Index samples) {
      const Eigen::Index nr = std::min<Eigen::Index>(reference_points_.cols(), samples);
      const Similarity inv = t.inverse();
      const double d = od / t.scale;
      double sum = 0.0;
      for (Eigen::Index k = 0; k < nr; ++k) {
        const double e = grid.nearest_within(inv.apply(Vector3d(reference_points_.col(k * reference_points_.cols() / nr))), d) / d;
        sum += e * e;
      }
      return sum / static_cast<double>(nr);
    };

    const std::vector<const Eigen::Matrix3Xd*> whole_coarse(starts.size(), &coarse_pts), whole_fine(starts.size(), &pts);
    // Ranked by the trimmed RMS scan → reference (in overlap distances) plus the truncated chamfer
    // distance reference → scan: with 24 axis rotations to choose from, a half-missing scan turned upside
    // down can sit on the reference with a small RMS (seen: 178.7° off), but it covers less of it.
    const auto by_fit = [&](const IcpResult& r) { return r.rms / od + uncovered(r.transform, 500); };
    RMORPH_ASSIGN_OR_RETURN(Search whole, search(starts, whole_coarse, whole_fine, out.names, by_fit, 0.0, 1.0));
    out.rms = whole.start_rms;
    out.survivors = whole.survivors;
    out.start = static_cast<int>(whole.best);
    out.fin = whole.fin;
    out.uncovered = uncovered(out.fin.transform, 1500);
    if (!regions) return out;

    // Regions: balls of the reference's half diagonal (in scan units) around centres spread over the
    // samples by farthest-point sampling, at most options.max_regions of them.
    const double radius = 0.5 * diagonal_ / s0, spacing = options.region_spacing * radius;
    std::vector<Eigen::Index> centres{0};
    std::vector<double> nearest(static_cast<std::size_t>(m), std::numeric_limits<double>::infinity());
    while (static_cast<int>(centres.size()) < options.max_regions) {
      const Vector3d c = pts.col(centres.back());
      Eigen::Index far = 0;
      for (Eigen::Index i = 0; i < m; ++i) {
        double& d = nearest[static_cast<std::size_t>(i)];
        d = std::min(d, (pts.col(i) - c).norm());
        if (d > nearest[static_cast<std::size_t>(far)]) far = i;
      }
      if (nearest[static_cast<std::size_t>(far)] < spacing) break;
      centres.push_back(far);
    }
    std::vector<Eigen::Matrix3Xd> region_fine, region_coarse;
    std::vector<Similarity> region_starts;
    std::vector<std::string> region_names;
    std::vector<const Eigen::Matrix3Xd*> rc, rf;
    region_fine.reserve(centres.size());
    region_coarse.reserve(centres.size());
    for (std::size_t r = 0; r < centres.size(); ++r) {
      const Vector3d centre = pts.col(centres[r]);
      Eigen::Matrix3Xd f = columns_where(pts, [&](const Vector3d& x) { return (x - centre).norm() <= radius; });
      if (f.cols() < 30) continue;
      const Eigen::Index nc = std::min<Eigen::Index>(f.cols(), options.region_coarse_points);
      Eigen::Matrix3Xd cs(3, nc);
      for (Eigen::Index k = 0; k < nc; ++k) cs.col(k) = f.col(k * f.cols() / nc);
      Vector3d c;
      Eigen::Matrix3d axes;
      principal_axes(f, c, axes);
      region_fine.push_back(std::move(f));
      region_coarse.push_back(std::move(cs));
      const std::size_t before = region_starts.size();
      starts_of(c, axes, "region " + std::to_string(r) + " ", yaws, &region_starts, &region_names);
      for (std::size_t k = before; k < region_starts.size(); ++k) {
        rc.push_back(&region_coarse.back());
        rf.push_back(&region_fine.back());
      }
    }
    if (region_starts.empty()) return out;
    const auto by_cover = [&](const IcpResult& r) { return uncovered(r.transform, 500); };
    RMORPH_ASSIGN_OR_RETURN(Search reg, search(region_starts, rc, rf, region_names, by_cover, 1.0, 4.0));
    // The region's ball was placed blindly and may hold some of the body: refine twice more on the
    // samples that the found transform brings within the reference's ball (half its diagonal around its
    // centroid), i.e. on the face as now placed.
    if (refine_all) {
      for (int round = 0; round < 2; ++round) {
        const Similarity& t = reg.fin.transform;
        const Eigen::Matrix3Xd face = columns_where(
            pts, [&](const Vector3d& x) { return (t.apply(x) - centroid_).norm() <= 0.5 * diagonal_; });
        if (face.cols() < 30) break;
        RMORPH_ASSIGN_OR_RETURN(IcpResult r, refine(icp, face, reg.fin.transform, icp.max_iterations, slo, shi, cancel,
                                                    reg.fin.gate, workers));
        r.iterations += reg.fin.iterations;
        reg.fin = r;
      }
    }
    const double region_un = uncovered(reg.fin.transform, 1500);
    const std::size_t offset = out.names.size();
    out.names.insert(out.names.end(), region_names.begin(), region_names.end());
    out.rms.insert(out.rms.end(), reg.start_rms.begin(), reg.start_rms.end());
    for (const int k : reg.survivors) out.survivors.push_back(static_cast<int>(offset) + k);
    if (region_un < out.uncovered - options.region_margin) {
      out.fin = reg.fin;
      out.start = static_cast<int>(offset + reg.best);
      out.uncovered = region_un;
    }
    return out;
  };

  // Scale hypotheses. First the unit guess's (s0 = u_ref / u_scan). A scan in no standard unit
  // (photogrammetry, a unitless bust) or in one the size rule misreads gets the scale from its size too,
  // unless its unit was given, or the unit scale already covers the reference well (uncovered below
  // scale_search_cover), or the whole scan lies on the reference at the unit scale inside its bound and
  // is at least 1 / scale_search_ratio of its size (scale_search_overlap): the scan as large as the reference (a face) and scale_search_ratio times as large
  // (a head and shoulders, searched by region). Each hypothesis is searched within [s / f, s · f] (f =
  // max_scale_change); hypotheses within a factor sqrt(f) of one already tried are skipped. The one that
  // covers the reference best (smallest truncated chamfer distance) wins; another beats the unit guess
  // only by more than region_margin.
  const double s_unit = unit_.units_per_metre / rep.scan_unit.units_per_metre;
  std::vector<std::pair<double, std::string>> hypotheses{{s_unit, options.scan_unit.units_per_metre ? "given unit" : "unit guess"}};
  const bool scale_search = !options.landmarks && !options.scan_unit.units_per_metre && options.scale_search_cover > 0.0;
  if (scale_search) {
    for (const double ratio : {1.0, options.scale_search_ratio}) {
      const double s = ratio * unit_.size / rep.scan_unit.size;
      bool near = false;
      for (const auto& [h, name] : hypotheses) near = near || std::abs(std::log(s / h)) < 0.5 * std::log(icp.max_scale_change);
      if (!near) {
        char name[48];
        std::snprintf(name, sizeof name, "size x%.3g", ratio);
        hypotheses.emplace_back(s, name);
      }
    }
  }
  const double parts = static_cast<double>(hypotheses.size());
  RMORPH_ASSIGN_OR_RETURN(Attempt best, attempt(s_unit, 0.0, 1.0 / parts));
  std::size_t chosen = 0;
  const auto at_bound = [&](const Attempt& a, double s) {
    return std::abs(std::log(a.fin.transform.scale / s)) > 0.98 * std::log(icp.max_scale_change);
  };
  // The fraction of the scan's samples within the overlap distance of the reference under t.
  const auto overlap_of = [&](const Similarity& t) {
    Eigen::Index near = 0;
    for (Eigen::Index i = 0; i < m; ++i) near += index_->closest(t.apply(Vector3d(pts.col(i))), od).triangle >= 0;
    return static_cast<double>(near) / static_cast<double>(m);
  };
  // The skip needs the scan, at the scale found, at least 1 / scale_search_ratio of the reference's size:
  // a scan in no unit read as one that makes it small can also lie whole on the face, shrunk inside its
  // bound (seen: a 120 mm face crop in no unit read as inches, 0.12 of the face's size, 96 % uncovered).
  const bool covers_little = best.uncovered >= options.scale_search_cover;
  const bool part_of_face = covers_little &&
                            rep.scan_unit.size * best.fin.transform.scale >= unit_.size / options.scale_search_ratio &&
                            overlap_of(best.fin.transform) >= options.scale_search_overlap;
  const bool search_sizes = scale_search && (at_bound(best, s_unit) || (covers_little && !part_of_face));
  if (search_sizes) {
    rep.hypotheses = static_cast<int>(hypotheses.size());
    for (std::size_t h = 1; h < hypotheses.size(); ++h) {
      RMORPH_ASSIGN_OR_RETURN(Attempt a, attempt(hypotheses[h].first, static_cast<double>(h) / parts,
                                                 static_cast<double>(h + 1) / parts));
      const double margin = chosen == 0 ? options.region_margin : 0.0;
      if (a.uncovered < best.uncovered - margin) {
        best = std::move(a);
        chosen = h;
      }
    }
  }
  rep.start_scale = rep.hypothesis_scale = hypotheses[chosen].first;
  // A scale at the bound of its search is continued once from there with the bound recentred (on the
  // samples the result places within the reference's ball, as the region search's refinement).
  if (!options.landmarks && refine_all && at_bound(best, rep.start_scale)) {
    const Similarity t = best.fin.transform;
    const Eigen::Matrix3Xd face =
        columns_where(pts, [&](const Vector3d& x) { return (t.apply(x) - centroid_).norm() <= 0.5 * diagonal_; });
    if (face.cols() >= 30) {
      RMORPH_ASSIGN_OR_RETURN(IcpResult r, refine(icp, face, t, icp.max_iterations, t.scale / icp.max_scale_change,
                                                  t.scale * icp.max_scale_change, cancel, best.fin.gate, workers));
      r.iterations += best.fin.iterations;
      best.fin = r;
      rep.start_scale = t.scale;
    }
  }
  rep.scale_source = hypotheses[chosen].second;
  rep.scale_from_size = chosen > 0;  // hypotheses after the first are the size rule's
  rep.max_scale_change = icp.max_scale_change;
  rep.uncovered = best.uncovered;
  rep.start_names = std::move(best.names);
  rep.start_rms = std::move(best.rms);
  rep.survivors = std::move(best.survivors);
  rep.start = best.start;
  const IcpResult& fin = best.fin;
  rep.transform = fin.transform;
  rep.rms = fin.rms;
  rep.iterations = fin.iterations;
  rep.converged = fin.converged;
  rep.overlap = overlap_of(fin.transform);
  report_progress(progress, "align", 1.0);
  return rep;
}

StatusOr<AlignReport> align_to_reference(const mesh::Mesh& scan, const mesh::Mesh& reference, const AlignOptions& options,
                                         ProgressSink* progress, const CancelToken* cancel) {
  RMORPH_ASSIGN_OR_RETURN(Aligner a, Aligner::create(reference, options));
  return a.align(scan, progress, cancel);
}

}  // namespace rmorph::align
