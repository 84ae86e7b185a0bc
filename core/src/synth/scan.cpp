// Scanner simulation for ground-truth correspondence tests. The sampling follows a cylindrical range
// scanner (Cyberware-style, the paper's sec. 2.1 data): a regular grid in (φ, h), here rotated, warped to
// vary its density and jittered, each sample taking the outermost surface along its ray; range-image
// triangulation along the shorter diagonal with a maximum edge length (Turk & Levoy, "Zippered polygon
// meshes from range images", SIGGRAPH 1994). Holes are level sets of a per-region key (distance to an eye,
// a nostril, a dropout centre, or to the forehead, chin and side cuts, with smooth noise), cut at the
// quantile that removes exactly the requested fraction. Random rotations: a uniform axis (normalised
// Gaussian vector) and an angle uniform in [0, max].
#include "rmorph/synth/scan.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <numbers>
#include <numeric>

#include "rmorph/mesh/surface_index.hpp"
#include "rmorph/synth/simple_face.hpp"

namespace rmorph::synth {

namespace {

using Eigen::Vector2d;

/// Uniform bucket grid over the uv domain of the scannable reference triangles.
class UvLocator {
 public:
  explicit UvLocator(const FaceClass& fc) : fc_(fc) {
    lo_ = Vector2d::Constant(std::numeric_limits<double>::max());
    hi_ = -lo_;
    std::vector<Eigen::Index> tris;
    for (Eigen::Index t = 0; t < fc.reference.num_triangles(); ++t) {
      if (fc.scannable[t] == 0) continue;
      tris.push_back(t);
      for (int k = 0; k < 3; ++k) {
        const Vector2d p = fc.uv.col(fc.reference.triangles(k, t)).cast<double>();
        lo_ = lo_.cwiseMin(p);
        hi_ = hi_.cwiseMax(p);
      }
    }
    const Vector2d ext = (hi_ - lo_).cwiseMax(1e-9);
    const double cells = std::max<double>(1.0, static_cast<double>(tris.size()) / 2.0);
    const double cell = std::sqrt(ext.x() * ext.y() / cells);
    nx_ = std::max(1, static_cast<int>(std::ceil(ext.x() / cell)));
    ny_ = std::max(1, static_cast<int>(std::ceil(ext.y() / cell)));
    cell_ = Vector2d(ext.x() / nx_, ext.y() / ny_);
    std::vector<int> count(static_cast<std::size_t>(nx_) * ny_ + 1, 0);
    auto range = [&](Eigen::Index t, int& x0, int& x1, int& y0, int& y1) {
      Vector2d a = Vector2d::Constant(std::numeric_limits<double>::max()), b = -a;
      for (int k = 0; k < 3; ++k) {
        const Vector2d p = fc_.uv.col(fc_.reference.triangles(k, t)).cast<double>();
        a = a.cwiseMin(p);
        b = b.cwiseMax(p);
      }
      x0 = cx(a.x()); x1 = cx(b.x()); y0 = cy(a.y()); y1 = cy(b.y());
    };
    for (const Eigen::Index t : tris) {
      int x0, x1, y0, y1;
      range(t, x0, x1, y0, y1);
      for (int y = y0; y <= y1; ++y)
        for (int x = x0; x <= x1; ++x) ++count[static_cast<std::size_t>(y) * nx_ + x + 1];
    }
    std::partial_sum(count.begin(), count.end(), count.begin());
    start_ = count;
    items_.resize(static_cast<std::size_t>(count.back()));
    for (const Eigen::Index t : tris) {
      int x0, x1, y0, y1;
      range(t, x0, x1, y0, y1);
      for (int y = y0; y <= y1; ++y)
        for (int x = x0; x <= x1; ++x) items_[static_cast<std::size_t>(count[static_cast<std::size_t>(y) * nx_ + x]++)] = static_cast<std::int32_t>(t);
    }
    for (const Eigen::Index t : tris) area_ += std::abs(signed_area(t));
  }

  [[nodiscard]] const Vector2d& lo() const { return lo_; }
  [[nodiscard]] const Vector2d& hi() const { return hi_; }
  [[nodiscard]] double area() const { return area_; }

  /// The triangle under uv point q whose surface point on `positions` is farthest from the axis, or −1.
  std::int32_t locate(const Vector2d& q, const Matrix3Xf& positions, Vector3d& bary) const {
    if (q.x() < lo_.x() || q.y() < lo_.y() || q.x() > hi_.x() || q.y() > hi_.y()) return -1;
    const std::size_t c = static_cast<std::size_t>(cy(q.y())) * nx_ + cx(q.x());
    std::int32_t best = -1;
    double best_r = -1.0;
    for (int i = start_[c]; i < start_[c + 1]; ++i) {
      const std::int32_t t = items_[static_cast<std::size_t>(i)];
      const auto tri = fc_.reference.triangles.col(t);
      const Vector2d a = fc_.uv.col(tri[0]).cast<double>(), b = fc_.uv.col(tri[1]).cast<double>(),
                     d = fc_.uv.col(tri[2]).cast<double>();
      const double den = (b - a).x() * (d - a).y() - (b - a).y() * (d - a).x();
      if (std::abs(den) < 1e-18) continue;
      const double l1 = ((q - a).x() * (d - a).y() - (q - a).y() * (d - a).x()) / den;
      const double l2 = ((b - a).x() * (q - a).y() - (b - a).y() * (q - a).x()) / den;
      const double l0 = 1.0 - l1 - l2;
      constexpr double eps = -1e-9;
      if (l0 < eps || l1 < eps || l2 < eps) continue;
      Vector3d w(std::max(l0, 0.0), std::max(l1, 0.0), std::max(l2, 0.0));
      w /= w.sum();
      const Vector3d p = w[0] * positions.col(tri[0]).cast<double>() + w[1] * positions.col(tri[1]).cast<double>() +
                         w[2] * positions.col(tri[2]).cast<double>();
      const double r = std::hypot(p.x(), p.z() - fc_.axis_z);
      if (r > best_r) {
        best_r = r;
        best = t;
        bary = w;
      }
    }
    return best;
  }

 private:
  int cx(double x) const { return std::clamp(static_cast<int>((x - lo_.x()) / cell_.x()), 0, nx_ - 1); }
  int cy(double y) const { return std::clamp(static_cast<int>((y - lo_.y()) / cell_.y()), 0, ny_ - 1); }
  double signed_area(Eigen::Index t) const {
    const auto tri = fc_.reference.triangles.col(t);
    const Vector2d a = fc_.uv.col(tri[0]).cast<double>(), b = fc_.uv.col(tri[1]).cast<double>(),
                   d = fc_.uv.col(tri[2]).cast<double>();
    return 0.5 * ((b - a).x() * (d - a).y() - (b - a).y() * (d - a).x());
  }

  const FaceClass& fc_;
  Vector2d lo_, hi_, cell_;
  int nx_ = 1, ny_ = 1;
  double area_ = 0.0;
  std::vector<int> start_;
  std::vector<std::int32_t> items_;
};

/// A monotone warp of [0, 1] onto itself with derivative 1 + a·cos(2πf s + p) (a < 1): density varies.
struct Warp {
  double a = 0.0, f = 1.0, p = 0.0;
  [[nodiscard]] double operator()(double s) const {
    const double w = 2.0 * std::numbers::pi * f;
    return s + a / w * (std::sin(w * s + p) - std::sin(p));
  }
  [[nodiscard]] double slope(double s) const { return 1.0 + a * std::cos(2.0 * std::numbers::pi * f * s + p); }
};

struct Sampling {
  std::vector<std::int32_t> tri;  // per vertex: reference triangle
  std::vector<Vector3d> bary, pos;
  std::vector<Vector2d> uv;       // the sample's point in the class's uv domain
  std::vector<Eigen::Vector3i> faces;
};

Vector3d surface_point(const Matrix3Xi& tris, const Matrix3Xf& positions, std::int32_t t, const Vector3d& w);

/// Samples the face on a rotated, warped, jittered grid of spacing `d` (uv metres), triangulates it along
/// the shorter 3D diagonal, drops triangles with an edge over 6·d and vertices in no triangle.
Sampling sample_grid(const UvLocator& loc, const mesh::Mesh& face, double d, Rng& rng) {
  const double theta = rng.uniform() * std::numbers::pi;
  const double ct = std::cos(theta), st = std::sin(theta);
  Vector2d rlo = Vector2d::Constant(std::numeric_limits<double>::max()), rhi = -rlo;
  for (int k = 0; k < 4; ++k) {
    const Vector2d c((k & 1) ? loc.hi().x() : loc.lo().x(), (k & 2) ? loc.hi().y() : loc.lo().y());
    const Vector2d r(ct * c.x() + st * c.y(), -st * c.x() + ct * c.y());
    rlo = rlo.cwiseMin(r);
    rhi = rhi.cwiseMax(r);
  }
  const Warp wa{0.6 * rng.uniform(), 1.0 + std::floor(rng.uniform() * 2.0), 2.0 * std::numbers::pi * rng.uniform()};
  const Warp wb{0.6 * rng.uniform(), 1.0 + std::floor(rng.uniform() * 2.0), 2.0 * std::numbers::pi * rng.uniform()};
  const int na = std::max(2, static_cast<int>(std::ceil((rhi.x() - rlo.x()) / d)) + 1);
  const int nb = std::max(2, static_cast<int>(std::ceil((rhi.y() - rlo.y()) / d)) + 1);
  Sampling all;
  std::vector<std::int32_t> index(static_cast<std::size_t>(na) * nb, -1);
  for (int j = 0; j < nb; ++j) {
    const double tb = static_cast<double>(j) / (nb - 1);
    for (int i = 0; i < na; ++i) {
      const double ta = static_cast<double>(i) / (na - 1);
      const double ja = 0.3 * (2.0 * rng.uniform() - 1.0) / (na - 1);
      const double jb = 0.3 * (2.0 * rng.uniform() - 1.0) / (nb - 1);
      const double a = rlo.x() + (rhi.x() - rlo.x()) * wa(std::clamp(ta + ja, 0.0, 1.0));
      const double b = rlo.y() + (rhi.y() - rlo.y()) * wb(std::clamp(tb + jb, 0.0, 1.0));
      const Vector2d q(ct * a - st * b, st * a + ct * b);
      Vector3d w;
      const std::int32_t t = loc.locate(q, face.positions, w);
      if (t < 0) continue;
      index[static_cast<std::size_t>(j) * na + i] = static_cast<std::int32_t>(all.tri.size());
      all.tri.push_back(t);
      all.bary.push_back(w);
      all.uv.push_back(q);
      all.pos.push_back(surface_point(face.triangles, face.positions, t, w));
    }
  }
  const double max_edge2 = 36.0 * d * d;
  auto ok = [&](int x, int y, int z) {
    return (all.pos[x] - all.pos[y]).squaredNorm() <= max_edge2 && (all.pos[y] - all.pos[z]).squaredNorm() <= max_edge2 &&
           (all.pos[z] - all.pos[x]).squaredNorm() <= max_edge2;
  };
  auto add = [&](int x, int y, int z) {
    if (x >= 0 && y >= 0 && z >= 0 && ok(x, y, z)) all.faces.emplace_back(x, y, z);
  };
  for (int j = 0; j + 1 < nb; ++j) {
    for (int i = 0; i + 1 < na; ++i) {
      const int a = index[static_cast<std::size_t>(j) * na + i], b = index[static_cast<std::size_t>(j) * na + i + 1];
      const int c = index[static_cast<std::size_t>(j + 1) * na + i], e = index[static_cast<std::size_t>(j + 1) * na + i + 1];
      // Corners a (i, j), b (i+1, j), c (i, j+1), e (i+1, j+1): CCW in uv, so CCW seen from outside.
      bool split_ae = true;
      if (a >= 0 && b >= 0 && c >= 0 && e >= 0) {
        split_ae = (all.pos[a] - all.pos[e]).squaredNorm() <= (all.pos[b] - all.pos[c]).squaredNorm();
      } else {
        split_ae = (a < 0 || e < 0) ? false : true;
      }
      if (split_ae) {
        add(a, b, e);
        add(a, e, c);
      } else {
        add(a, b, c);
        add(b, e, c);
      }
    }
  }
  // Keep the vertices some triangle uses, in sample order.
  std::vector<std::int32_t> remap(all.tri.size(), -1);
  for (const auto& f : all.faces) for (int k = 0; k < 3; ++k) remap[static_cast<std::size_t>(f[k])] = 0;
  Sampling s;
  for (std::size_t i = 0; i < all.tri.size(); ++i) {
    if (remap[i] < 0) continue;
    remap[i] = static_cast<std::int32_t>(s.tri.size());
    s.tri.push_back(all.tri[i]);
    s.bary.push_back(all.bary[i]);
    s.uv.push_back(all.uv[i]);
    s.pos.push_back(all.pos[i]);
  }
  s.faces.reserve(all.faces.size());
  for (const auto& f : all.faces) s.faces.emplace_back(remap[f[0]], remap[f[1]], remap[f[2]]);
  return s;
}

/// Smooth random field in uv (sum of plane waves, wavelengths 2–6 cm), amplitude about 1.
struct SmoothNoise {
  Eigen::Matrix<double, 2, 5> k;
  Eigen::Matrix<double, 5, 1> phase;
  explicit SmoothNoise(Rng& rng) {
    for (int i = 0; i < 5; ++i) {
      const double ang = 2.0 * std::numbers::pi * rng.uniform();
      const double len = 0.02 + 0.04 * rng.uniform();
      k.col(i) = 2.0 * std::numbers::pi / len * Vector2d(std::cos(ang), std::sin(ang));
      phase[i] = 2.0 * std::numbers::pi * rng.uniform();
    }
  }
  [[nodiscard]] double operator()(const Vector2d& q) const {
    double v = 0.0;
    for (int i = 0; i < 5; ++i) v += std::sin(k.col(i).dot(q) + phase[i]);
    return v / std::sqrt(2.5);
  }
};

/// Per-sample hole keys: the smallest ones go first. Regions (each present at random): eyes, nostrils,
/// under the chin, the forehead, the two sides, and 1–5 specular dropouts.
std::vector<double> hole_keys(const FaceClass& fc, const UvLocator& loc, const std::vector<Vector2d>& uv, Rng& rng) {
  const FaceLandmarks& l = fc.landmarks;
  const double width = loc.hi().x() - loc.lo().x(), height = loc.hi().y() - loc.lo().y();
  constexpr double kOff = std::numeric_limits<double>::infinity();
  auto on = [&](double p, double scale_lo, double scale_hi) {
    const double c = scale_lo + (scale_hi - scale_lo) * rng.uniform();
    return rng.uniform() < p ? c : kOff;
  };
  const double eye_l = on(0.85, 0.7, 1.3), eye_r = on(0.85, 0.7, 1.3);
  const double nos_l = on(0.6, 1.0, 1.6), nos_r = on(0.6, 1.0, 1.6);
  const double chin = on(0.8, 0.7, 1.4), forehead = on(0.85, 0.7, 1.4);
  const double side_l = on(0.85, 0.7, 1.4), side_r = on(0.85, 0.7, 1.4);
  const double tilt_f = 0.6 * (2.0 * rng.uniform() - 1.0), tilt_c = 0.6 * (2.0 * rng.uniform() - 1.0);
  const int spots = 1 + static_cast<int>(std::floor(rng.uniform() * 5.0));
  std::vector<Vector2d> spot_c(static_cast<std::size_t>(spots));
  std::vector<double> spot_r(static_cast<std::size_t>(spots)), spot_k(static_cast<std::size_t>(spots));
  for (int i = 0; i < spots; ++i) {
    spot_c[i] = Vector2d(l.nose_tip.x() + 0.7 * (l.eye_right.x() - l.eye_left.x()) * (2.0 * rng.uniform() - 1.0),
                         l.chin.y() + (l.eye_left.y() + 0.03 - l.chin.y()) * rng.uniform());
    spot_r[i] = 0.004 + 0.008 * rng.uniform();
    spot_k[i] = 1.2 + 1.3 * rng.uniform();
  }
  const SmoothNoise noise(rng);
  const double r = l.eye_radius;
  std::vector<double> keys(uv.size());
  for (std::size_t i = 0; i < uv.size(); ++i) {
    const Vector2d& q = uv[i];
    auto ell = [&](const Vector2d& c, double rx, double ry) { return std::hypot((q.x() - c.x()) / rx, (q.y() - c.y()) / ry); };
    double k = kOff;
    k = std::min(k, eye_l * ell(l.eye_left, 1.3 * r, r));
    k = std::min(k, eye_r * ell(l.eye_right, 1.3 * r, r));
    k = std::min(k, nos_l * ell(l.nostril_left, 0.45 * r, 0.35 * r));
    k = std::min(k, nos_r * ell(l.nostril_right, 0.45 * r, 0.35 * r));
    k = std::min(k, chin * ((q.y() - loc.lo().y()) / (0.12 * height) + tilt_c * q.x() / width));
    k = std::min(k, forehead * ((loc.hi().y() - q.y()) / (0.12 * height) + tilt_f * q.x() / width));
    k = std::min(k, side_l * (q.x() - loc.lo().x()) / (0.12 * width));
    k = std::min(k, side_r * (loc.hi().x() - q.x()) / (0.12 * width));
    for (int s = 0; s < spots; ++s) k = std::min(k, spot_k[s] * ell(spot_c[s], spot_r[s], spot_r[s]));
    keys[i] = k + 0.2 * noise(q);
  }
  return keys;
}

Vector3d surface_point(const Matrix3Xi& tris, const Matrix3Xf& positions, std::int32_t t, const Vector3d& w) {
  const auto c = tris.col(t);
  return w[0] * positions.col(c[0]).cast<double>() + w[1] * positions.col(c[1]).cast<double>() +
         w[2] * positions.col(c[2]).cast<double>();
}

/// The skin detail of ScanOptions::detail as a linear RGB factor at a point q of the class's (φ, h)
/// domain (metres): pores, freckles, moles, brows. Built from a fixed seed, so every scan of the class
/// has the same detail on the same surface points.
class SurfaceDetail {
 public:
  SurfaceDetail(const FaceClass& fc, const Vector2d& lo, const Vector2d& hi, double strength)
      : lo_(lo), strength_(strength), landmarks_(fc.landmarks) {
    Rng rng(0xD37A11ULL);  // fixed: the detail belongs to the class, not to a scan
    const Vector2d ext = hi - lo;
    const auto add = [&](int count, double r0, double r1, const Vector3d& tint) {
      for (int k = 0; k < count; ++k) {
        const Vector2d c(lo.x() + rng.uniform() * ext.x(), lo.y() + rng.uniform() * ext.y());
        dots_.push_back({c, r0 + (r1 - r0) * rng.uniform(), tint});
      }
    };
    add(static_cast<int>(ext.x() * ext.y() / (0.008 * 0.008)), 0.6e-3, 1.4e-3, Vector3d(0.80, 0.68, 0.60));  // freckles
    add(12, 1.5e-3, 2.5e-3, Vector3d(0.45, 0.36, 0.32));                                                    // moles
    nx_ = std::max(1, static_cast<int>(std::ceil(ext.x() / kCell)));
    ny_ = std::max(1, static_cast<int>(std::ceil(ext.y() / kCell)));
    cells_.resize(static_cast<std::size_t>(nx_) * static_cast<std::size_t>(ny_));
    for (std::size_t i = 0; i < dots_.size(); ++i) cells_[cell_of(dots_[i].centre)].push_back(static_cast<int>(i));
  }

  [[nodiscard]] Vector3d factor(const Vector2d& q) const {
    if (strength_ <= 0.0) return Vector3d::Ones();
    Vector3d f = Vector3d::Ones();
    // Pores: smooth value noise on 0.8 mm cells, darkening by up to 8 % (times the strength).
    const double px = (q.x() - lo_.x()) / kPore, py = (q.y() - lo_.y()) / kPore;
    const double fx = std::floor(px), fy = std::floor(py);
    const double ax = smooth(px - fx), ay = smooth(py - fy);
    const auto ix = static_cast<std::int64_t>(fx), iy = static_cast<std::int64_t>(fy);
    const double n = (1 - ay) * ((1 - ax) * hash01(ix, iy) + ax * hash01(ix + 1, iy)) +
                     ay * ((1 - ax) * hash01(ix, iy + 1) + ax * hash01(ix + 1, iy + 1));
    f *= 1.0 - 0.08 * strength_ * n;
    // Freckles and moles: dots with a smooth rim, darkening towards their tint.
    const int cx = cell_x(q.x()), cy = cell_y(q.y());
    for (int y = std::max(0, cy - 1); y <= std::min(ny_ - 1, cy + 1); ++y) {
      for (int x = std::max(0, cx - 1); x <= std::min(nx_ - 1, cx + 1); ++x) {
        for (const int i : cells_[static_cast<std::size_t>(y) * static_cast<std::size_t>(nx_) + static_cast<std::size_t>(x)]) {
          const Dot& d = dots_[static_cast<std::size_t>(i)];
          const double r = (q - d.centre).norm() / d.radius;
          if (r >= 1.0) continue;
          const double w = std::min(1.0, strength_) * (1.0 - smooth(r));
          f = f.cwiseProduct(Vector3d::Ones() + w * (d.tint - Vector3d::Ones()));
        }
      }
    }
    // Brows: an arch 25 mm above each eye, 50 × 12 mm, of hair-like stripes (1.2 mm period).
    for (const Vector2d& eye : {landmarks_.eye_left, landmarks_.eye_right}) {
      const Vector2d b = q - (eye + Vector2d(0.0, 0.025));
      const double e = std::hypot(b.x() / 0.025, (b.y() + 0.004 * (b.x() / 0.025) * (b.x() / 0.025)) / 0.006);
      if (e >= 1.0) continue;
      const double hair = 0.6 + 0.4 * std::cos(2.0 * std::numbers::pi * (b.x() + 0.3 * b.y()) / 1.2e-3);
      const double w = std::min(1.0, strength_) * (1.0 - smooth(e)) * hair;
      f = f.cwiseProduct(Vector3d::Ones() + w * (Vector3d(0.35, 0.28, 0.24) - Vector3d::Ones()));
    }
    return f;
  }

 private:
  static constexpr double kCell = 4e-3, kPore = 0.8e-3;
  struct Dot {
    Vector2d centre;
    double radius;
    Vector3d tint;
  };
  static double smooth(double t) { return t * t * (3.0 - 2.0 * t); }
  static double hash01(std::int64_t x, std::int64_t y) {  // a splitmix64 of the cell, in [0, 1)
    std::uint64_t z = static_cast<std::uint64_t>(x) * 0x9E3779B97F4A7C15ULL ^ static_cast<std::uint64_t>(y) * 0xC2B2AE3D27D4EB4FULL;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return static_cast<double>((z ^ (z >> 31)) >> 11) * 0x1.0p-53;
  }
  int cell_x(double x) const { return std::clamp(static_cast<int>((x - lo_.x()) / kCell), 0, nx_ - 1); }
  int cell_y(double y) const { return std::clamp(static_cast<int>((y - lo_.y()) / kCell), 0, ny_ - 1); }
  std::size_t cell_of(const Vector2d& q) const {
    return static_cast<std::size_t>(cell_y(q.y())) * static_cast<std::size_t>(nx_) + static_cast<std::size_t>(cell_x(q.x()));
  }
  Vector2d lo_;
  double strength_;
  FaceLandmarks landmarks_;
  std::vector<Dot> dots_;
  int nx_ = 1, ny_ = 1;
  std::vector<std::vector<int>> cells_;
};

/// The texture of ScanOptions::texture_size over the locator's (φ, h) box, texel (i, j) at
/// (lo.x + (i + ½)·ext.x / w, hi.y − (j + ½)·ext.y / h) (row 0 at the top of the face): the face's colour
/// at the outermost surface point there, times the detail, plus colour noise; sRGB bytes.
mesh::TextureImage face_texture(const FaceClass& fc, const UvLocator& loc, const mesh::Mesh& face, int size,
                                double detail, double color_noise, Rng& rng) {
  const Vector2d lo = loc.lo(), hi = loc.hi(), ext = hi - lo;
  const SurfaceDetail skin(fc, lo, hi, detail);
  mesh::TextureImage im;
  im.width = im.height = size;
  im.rgb.resize(3 * static_cast<std::size_t>(size) * static_cast<std::size_t>(size));
  Vector3d last = Vector3d::Constant(0.5);  // texels off the surface take the colour of the last one on it
  for (int j = 0; j < size; ++j) {
    for (int i = 0; i < size; ++i) {
      const Vector2d q(lo.x() + (i + 0.5) * ext.x() / size, hi.y() - (j + 0.5) * ext.y() / size);
      Vector3d bary;
      const std::int32_t t = loc.locate(q, face.positions, bary);
      if (t >= 0) last = surface_point(fc.reference.triangles, face.colors, t, bary).cwiseProduct(skin.factor(q));
      for (int c = 0; c < 3; ++c) {
        const double v = std::clamp(last[c] + color_noise * rng.gaussian(), 0.0, 1.0);
        im.rgb[3 * (static_cast<std::size_t>(j) * static_cast<std::size_t>(size) + static_cast<std::size_t>(i)) +
               static_cast<std::size_t>(c)] = static_cast<std::uint8_t>(std::lround(255.0 * mesh::linear_to_srgb(v)));
      }
    }
  }
  return im;
}

}  // namespace

Status validate(const ScanOptions& o) {
  if (o.min_vertices < 100 || o.max_vertices < o.min_vertices || o.max_vertices > 2'000'000) {
    return invalid_argument("vertices: need 100 <= MIN <= MAX <= 2000000, got " + std::to_string(o.min_vertices) +
                            ":" + std::to_string(o.max_vertices));
  }
  if (!(o.missing >= 0.0 && o.missing <= 0.6)) return invalid_argument("missing: must be in [0, 0.6]");
  if (!(o.rotate_deg >= 0.0 && o.rotate_deg <= 180.0)) return invalid_argument("rotate: must be in [0, 180] degrees");
  if (!(o.translate_m >= 0.0 && std::isfinite(o.translate_m))) return invalid_argument("translate: must be >= 0");
  if (!(o.scale_jitter >= 0.0 && o.scale_jitter < 0.5)) return invalid_argument("scale jitter: must be in [0, 0.5)");
  if (!(o.unit_factor > 0.0 && std::isfinite(o.unit_factor))) return invalid_argument("unit factor: must be > 0");
  if (!(o.noise_mm >= 0.0 && std::isfinite(o.noise_mm))) return invalid_argument("noise: must be >= 0 mm");
  if (!(o.outlier_fraction >= 0.0 && o.outlier_fraction <= 0.1)) return invalid_argument("outliers: must be in [0, 0.1]");
  if (!(o.outlier_mm >= 0.0 && std::isfinite(o.outlier_mm))) return invalid_argument("outlier size: must be >= 0 mm");
  if (!(o.color_noise >= 0.0 && o.color_noise <= 1.0)) return invalid_argument("colour noise: must be in [0, 1]");
  if (!(o.exaggerate >= 0.0 && o.exaggerate <= 5.0)) return invalid_argument("exaggerate: must be in [0, 5]");
  if (o.texture_size < 0 || o.texture_size > 8192) return invalid_argument("texture size: must be in 0..8192 texels");
  if (!(o.detail >= 0.0 && o.detail <= 4.0)) return invalid_argument("detail: must be in [0, 4]");
  return ok_status();
}

Eigen::Matrix4d Scan::transform() const {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = unit_factor * scale * rotation;
  m.topRightCorner<3, 1>() = unit_factor * translation;
  return m;
}

std::uint64_t scan_seed(std::uint64_t seed, std::uint64_t index) {
  Rng r(seed ^ (0xD1B54A32D192ED03ULL * (index + 1)));
  return r.next_u64();
}

StatusOr<mesh::Mesh> make_registered_example(const FaceClass& fc, const ExampleOptions& o, std::uint64_t seed,
                                            mesh::Mesh* truth) {
  if (!(o.missing >= 0.0 && o.missing <= 0.6) || !(o.noise_mm >= 0.0) || !std::isfinite(o.noise_mm) ||
      !(o.color_noise >= 0.0 && o.color_noise <= 1.0)) {
    return invalid_argument("example: missing must be in [0, 0.6], noise >= 0 and colour noise in [0, 1]");
  }
  const Eigen::Index n = fc.num_vertices();
  if (n < 3 || fc.uv.cols() != n || fc.scannable.size() != fc.reference.num_triangles()) {
    return invalid_argument("face class: reference, uv and scannable sizes do not match");
  }
  Rng rng(seed);
  VectorXd alpha(fc.shape_components()), beta(fc.color_components());
  for (auto& a : alpha) a = rng.gaussian();
  for (auto& b : beta) b = rng.gaussian();
  mesh::Mesh face = fc.instance(alpha, beta);
  mesh::Mesh ex = face;
  const Matrix3Xf normals = mesh::vertex_normals(face);
  for (Eigen::Index i = 0; i < n; ++i) {
    ex.positions.col(i) += normals.col(i) * static_cast<float>(1e-3 * o.noise_mm * rng.gaussian());
  }
  if (ex.has_colors()) {
    for (Eigen::Index i = 0; i < ex.colors.size(); ++i) {
      ex.colors.data()[i] = std::clamp(ex.colors.data()[i] + static_cast<float>(o.color_noise * rng.gaussian()), 0.0f, 1.0f);
    }
  }
  // Candidates: every vertex a triangle uses (a registered example may cover more than one scanner view
  // does); holes remove the fraction `missing` of them with the smallest hole key, as make_scan does to
  // its samples.
  std::vector<Eigen::Index> scannable;
  std::vector<std::uint8_t> in(static_cast<std::size_t>(n), 0);
  for (Eigen::Index t = 0; t < fc.reference.num_triangles(); ++t) {
    for (int k = 0; k < 3; ++k) in[static_cast<std::size_t>(fc.reference.triangles(k, t))] = 1;
  }
  for (Eigen::Index i = 0; i < n; ++i)
    if (in[static_cast<std::size_t>(i)] != 0) scannable.push_back(i);
  ex.valid = MaskX::Zero(n);
  if (scannable.empty()) return invalid_argument("face class: no triangle");
  const UvLocator loc(fc);
  std::vector<Vector2d> uv(scannable.size());
  for (std::size_t k = 0; k < scannable.size(); ++k) uv[k] = fc.uv.col(scannable[k]).cast<double>();
  Rng hole_rng(rng.next_u64());
  const std::vector<double> keys = hole_keys(fc, loc, uv, hole_rng);
  std::vector<std::size_t> order(keys.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return keys[a] < keys[b]; });
  const auto cut = static_cast<std::size_t>(std::llround(o.missing * static_cast<double>(order.size())));
  for (std::size_t k = cut; k < order.size(); ++k) ex.valid[scannable[order[k]]] = 1;
  if (truth != nullptr) *truth = std::move(face);
  return ex;
}

StatusOr<Scan> make_scan(const FaceClass& fc, const ScanOptions& o, std::uint64_t seed) {
  RMORPH_RETURN_IF_ERROR(validate(o));
  if (fc.num_vertices() < 3 || fc.uv.cols() != fc.num_vertices() || fc.scannable.size() != fc.reference.num_triangles()) {
    return invalid_argument("face class: reference, uv and scannable sizes do not match");
  }
  Rng rng(seed);
  Scan scan;
  scan.shape_coefficients.resize(fc.shape_components());
  scan.color_coefficients.resize(fc.color_components());
  for (auto& a : scan.shape_coefficients) a = o.exaggerate * rng.gaussian();
  for (auto& b : scan.color_coefficients) b = rng.gaussian();
  scan.face = fc.instance(scan.shape_coefficients, scan.color_coefficients);
  const Matrix3Xi& rt = fc.reference.triangles;

  const UvLocator loc(fc);
  if (loc.area() <= 0.0) return invalid_data("face class: no scannable triangle");
  const int target = o.min_vertices + static_cast<int>(std::floor(rng.uniform() * (o.max_vertices - o.min_vertices + 1)));
  const double complete_target = target / (1.0 - o.missing);
  double d = std::sqrt(loc.area() / complete_target);
  Sampling s;
  for (int attempt = 0; attempt < 4; ++attempt) {  // the grid's bounding box and edge filter lose samples
    Rng grid_rng(rng.next_u64());
    s = sample_grid(loc, scan.face, d, grid_rng);
    const double ratio = static_cast<double>(s.tri.size()) / complete_target;
    if (std::abs(ratio - 1.0) < 0.03 || s.tri.empty()) break;
    d *= std::sqrt(ratio);
  }
  if (s.tri.size() < 100) return invalid_data("face class: fewer than 100 scan samples");
  scan.complete_vertices = static_cast<Eigen::Index>(s.tri.size());

  // Holes and cuts: remove the round(missing · complete) samples of smallest key, then the triangles
  // touching them and the vertices left in no triangle.
  const std::size_t nc = s.tri.size();
  std::vector<std::uint8_t> removed(nc, 0);
  Rng hole_rng(rng.next_u64());
  if (o.missing > 0.0) {
    const std::vector<double> keys = hole_keys(fc, loc, s.uv, hole_rng);
    std::vector<std::int32_t> order(nc);
    std::iota(order.begin(), order.end(), 0);
    const std::size_t cut = static_cast<std::size_t>(std::llround(o.missing * static_cast<double>(nc)));
    std::stable_sort(order.begin(), order.end(), [&](std::int32_t x, std::int32_t y) { return keys[x] < keys[y]; });
    for (std::size_t i = 0; i < cut && i < nc; ++i) removed[static_cast<std::size_t>(order[i])] = 1;
  }
  std::vector<std::int32_t> remap(nc, -1);
  std::vector<Eigen::Vector3i> faces;
  for (const auto& f : s.faces) {
    if (removed[f[0]] || removed[f[1]] || removed[f[2]]) continue;
    faces.push_back(f);
    for (int k = 0; k < 3; ++k) remap[f[k]] = 0;
  }
  Eigen::Index m = 0;
  for (std::size_t i = 0; i < nc; ++i) if (remap[i] == 0) remap[i] = static_cast<std::int32_t>(m++);
  if (m < 3) return invalid_data("face class: the scan lost every triangle to holes");
  scan.missing_fraction = 1.0 - static_cast<double>(m) / static_cast<double>(nc);

  mesh::Mesh& out = scan.mesh;
  out.positions.resize(3, m);
  out.colors.resize(3, m);
  out.triangles.resize(3, static_cast<Eigen::Index>(faces.size()));
  scan.ref_triangle.resize(static_cast<std::size_t>(m));
  scan.barycentric.resize(3, m);
  scan.outlier.assign(static_cast<std::size_t>(m), 0);
  for (std::size_t i = 0; i < nc; ++i) {
    if (remap[i] < 0) continue;
    const Eigen::Index v = remap[i];
    out.positions.col(v) = s.pos[i].cast<float>();
    scan.ref_triangle[static_cast<std::size_t>(v)] = s.tri[i];
    scan.barycentric.col(v) = s.bary[i].cast<float>();
    out.colors.col(v) = surface_point(rt, scan.face.colors, s.tri[i], s.bary[i]).cast<float>();
  }
  for (std::size_t f = 0; f < faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) out.triangles(k, static_cast<Eigen::Index>(f)) = remap[faces[f][k]];
  }

  // The texture (ScanOptions::texture_size): the image, each vertex at its (φ, h) in it, and the vertex
  // colours read from it. Its noise comes from a stream of its own, so scans without a texture are the
  // same with or without this option.
  if (o.texture_size > 0) {
    Rng texture_rng(scan_seed(seed, 0x7E47ULL));
    auto tex = std::make_shared<mesh::SurfaceTexture>();
    auto image = std::make_shared<mesh::TextureImage>(
        face_texture(fc, loc, scan.face, o.texture_size, o.detail, o.color_noise, texture_rng));
    const Vector2d lo = loc.lo(), ext = loc.hi() - loc.lo();
    Matrix2Xf vuv(2, m);
    for (std::size_t i = 0; i < nc; ++i) {
      if (remap[i] < 0) continue;
      vuv.col(remap[i]) = Eigen::Vector2f(static_cast<float>((s.uv[i].x() - lo.x()) / ext.x()),
                                          static_cast<float>((loc.hi().y() - s.uv[i].y()) / ext.y()));
    }
    tex->uv.resize(2, 3 * out.num_triangles());
    for (Eigen::Index f = 0; f < out.num_triangles(); ++f) {
      for (int k = 0; k < 3; ++k) tex->uv.col(3 * f + k) = vuv.col(out.triangles(k, f));
    }
    tex->image = Eigen::VectorXi::Zero(out.num_triangles());
    for (Eigen::Index v = 0; v < m; ++v) out.colors.col(v) = mesh::sample_bilinear(*image, vuv(0, v), vuv(1, v));
    tex->images.push_back(std::move(image));
    out.texture = std::move(tex);
  }

  // Noise along the normal, outlier spikes, colour noise (all in the face frame, metres).
  Rng noise_rng(rng.next_u64());
  scan.noise_m = o.noise_mm * 1e-3;
  if (o.noise_mm > 0.0 || o.outlier_fraction > 0.0) {
    const Matrix3Xf normals = mesh::vertex_normals(out);
    for (Eigen::Index v = 0; v < m; ++v) {
      double shift = scan.noise_m * noise_rng.gaussian();
      if (noise_rng.uniform() < o.outlier_fraction) {
        scan.outlier[static_cast<std::size_t>(v)] = 1;
        shift += (noise_rng.uniform() < 0.5 ? -1.0 : 1.0) * (0.5 + noise_rng.uniform()) * o.outlier_mm * 1e-3;
      }
      out.positions.col(v) += static_cast<float>(shift) * normals.col(v);
    }
  }
  if (o.color_noise > 0.0 && o.texture_size == 0) {  // (a texture has its noise per texel)
    for (Eigen::Index v = 0; v < m; ++v) {
      for (int c = 0; c < 3; ++c) out.colors(c, v) += static_cast<float>(o.color_noise * noise_rng.gaussian());
    }
  }
  out.colors = out.colors.cwiseMax(0.0f).cwiseMin(1.0f);

  // The similarity: rotation about a uniform axis by an angle uniform in [0, rotate], translation
  // uniform in the ball of radius translate, scale uniform in [1 − j, 1 + j], then the unit.
  Rng pose_rng(rng.next_u64());
  Vector3d axis(pose_rng.gaussian(), pose_rng.gaussian(), pose_rng.gaussian());
  if (axis.norm() < 1e-12) axis = Vector3d::UnitY();
  const double angle = o.rotate_deg * std::numbers::pi / 180.0 * pose_rng.uniform();
  scan.rotation = Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
  Vector3d dir(pose_rng.gaussian(), pose_rng.gaussian(), pose_rng.gaussian());
  if (dir.norm() < 1e-12) dir = Vector3d::UnitX();
  scan.translation = dir.normalized() * o.translate_m * std::cbrt(pose_rng.uniform());
  scan.scale = 1.0 + o.scale_jitter * (2.0 * pose_rng.uniform() - 1.0);
  scan.unit_factor = o.unit_factor;
  const Eigen::Matrix3d a = o.unit_factor * scan.scale * scan.rotation;
  const Vector3d t = o.unit_factor * scan.translation;
  for (Eigen::Index v = 0; v < m; ++v) {
    out.positions.col(v) = (a * out.positions.col(v).cast<double>() + t).cast<float>();
  }
  return scan;
}

Matrix3Xf truth_points(const mesh::Mesh& face, const std::vector<std::int32_t>& ref_triangle,
                       const Matrix3Xf& barycentric) {
  Matrix3Xf out(3, static_cast<Eigen::Index>(ref_triangle.size()));
  for (std::size_t i = 0; i < ref_triangle.size(); ++i) {
    out.col(static_cast<Eigen::Index>(i)) =
        surface_point(face.triangles, face.positions, ref_triangle[i],
                      barycentric.col(static_cast<Eigen::Index>(i)).cast<double>()).cast<float>();
  }
  return out;
}

Matrix3Xf true_positions_in_scan(const mesh::Mesh& face, const Eigen::Matrix4d& transform,
                                 const std::vector<std::int32_t>& ref_triangle, const Matrix3Xf& barycentric) {
  const Matrix3Xf on_face = truth_points(face, ref_triangle, barycentric);
  return ((transform.topLeftCorner<3, 3>() * on_face.cast<double>()).colwise() + transform.topRightCorner<3, 1>())
      .cast<float>();
}

StatusOr<mesh::Mesh> closest_in_true_pose(const mesh::Mesh& reference, const Eigen::Matrix4d& reference_transform,
                                          const mesh::Mesh& scan, const Eigen::Matrix4d& scan_transform, double gate) {
  RMORPH_ASSIGN_OR_RETURN(const mesh::SurfaceIndex index, mesh::SurfaceIndex::build(scan));
  const Eigen::Matrix4d to_scan = scan_transform * reference_transform.inverse();
  mesh::Mesh out = reference;
  out.colors.resize(3, 0);
  out.valid = MaskX::Zero(reference.num_vertices());
  for (Eigen::Index i = 0; i < reference.num_vertices(); ++i) {
    if (reference.has_mask() && !reference.valid(i)) continue;
    const Vector3d p = (to_scan * reference.positions.col(i).cast<double>().homogeneous()).head<3>();
    const mesh::ClosestPoint cp = index.closest(p, gate);
    if (cp.triangle < 0) continue;
    out.positions.col(i) = cp.point.cast<float>();
    out.valid(i) = 1;
  }
  return out;
}

std::vector<std::uint8_t> truth_binary(const Scan& scan) {
  const std::uint32_t m = static_cast<std::uint32_t>(scan.ref_triangle.size());
  std::vector<std::uint8_t> out(12 + static_cast<std::size_t>(m) * 17);
  std::memcpy(out.data(), "RMSYNTH1", 8);
  std::memcpy(out.data() + 8, &m, 4);
  std::uint8_t* p = out.data() + 12;
  for (std::uint32_t i = 0; i < m; ++i) {
    const std::uint32_t t = static_cast<std::uint32_t>(scan.ref_triangle[i]);
    std::memcpy(p, &t, 4);
    std::memcpy(p + 4, scan.barycentric.col(i).data(), 12);
    p += 16;
  }
  for (std::uint32_t i = 0; i < m; ++i) *p++ = i < scan.outlier.size() ? scan.outlier[i] : 0;
  return out;
}

StatusOr<ScanTruth> parse_truth_binary(std::span<const std::uint8_t> bytes, const std::string& name) {
  if (bytes.size() < 12 || std::memcmp(bytes.data(), "RMSYNTH1", 8) != 0) {
    return invalid_data(name + ": not an RMSYNTH1 truth file");
  }
  std::uint32_t m;
  std::memcpy(&m, bytes.data() + 8, 4);
  if (bytes.size() != 12 + static_cast<std::size_t>(m) * 17) {
    return invalid_data(name + ": expected " + std::to_string(12 + static_cast<std::size_t>(m) * 17) +
                        " bytes for " + std::to_string(m) + " vertices, got " + std::to_string(bytes.size()));
  }
  ScanTruth t;
  t.ref_triangle.resize(m);
  t.barycentric.resize(3, m);
  t.outlier.resize(m);
  const std::uint8_t* p = bytes.data() + 12;
  for (std::uint32_t i = 0; i < m; ++i) {
    std::uint32_t tri;
    std::memcpy(&tri, p, 4);
    if (tri > static_cast<std::uint32_t>(std::numeric_limits<std::int32_t>::max())) {
      return invalid_data(name + ": vertex " + std::to_string(i) + " has a triangle index out of range");
    }
    t.ref_triangle[i] = static_cast<std::int32_t>(tri);
    std::memcpy(t.barycentric.col(i).data(), p + 4, 12);
    if (!t.barycentric.col(i).allFinite()) return invalid_data(name + ": vertex " + std::to_string(i) + " has NaN barycentrics");
    p += 16;
  }
  std::memcpy(t.outlier.data(), p, m);
  return t;
}

}  // namespace rmorph::synth
