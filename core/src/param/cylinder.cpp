// The cylindrical parameterisation of Basso, Vetter & Blanz, "Regularized 3D Morphable Models", sec. 2.1
// (after Blanz & Vetter 1999): (φ, h, r) about a vertical axis, a mesh drawn as the image (r, R, G, B) by
// scan conversion of its triangles in the (φ, h) plane with edge functions and barycentric interpolation
// (Pineda, "A Parallel Algorithm for Polygon Rasterization", SIGGRAPH 1988), a max-r buffer keeping the
// outermost layer, and the inverse map ψ⁻¹ evaluated exactly on the triangles found through the pixels'
// records. The axis of `frame_from_mesh` is Kåsa's algebraic circle fit (Kåsa, IEEE Trans. Instrum. Meas.
// 25, 1976).
#include "rmorph/param/cylinder.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>

namespace rmorph::param {

namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kTwoPi = 2.0 * std::numbers::pi;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInsideEps = 1e-9;  // barycentric tolerance: a pixel centre on a shared edge is in both

/// A triangle's footprint in the (φ, h) plane: unwrapped φ (contiguous, the smallest in [c − π, c + π)),
/// h and r per corner.
struct Footprint {
  std::array<double, 3> phi{}, h{}, r{};
};

/// Unwraps three wrapped φ values by cutting the circle at their largest gap. Returns false when they span
/// more than π (the triangle's (x, z) projection surrounds the axis).
bool unwrap(std::array<double, 3>& phi) {
  std::array<int, 3> o{0, 1, 2};
  std::sort(o.begin(), o.end(), [&](int a, int b) { return phi[a] < phi[b]; });
  const double a = phi[o[0]], b = phi[o[1]], c = phi[o[2]];
  const double gap_ab = b - a, gap_bc = c - b, gap_wrap = a + kTwoPi - c;
  if (gap_wrap >= gap_ab && gap_wrap >= gap_bc) {
    return c - a <= kPi;
  }
  if (gap_ab >= gap_bc) {  // cut between a and b: a moves up a turn
    phi[o[0]] += kTwoPi;
    return a + kTwoPi - b <= kPi;
  }
  phi[o[0]] += kTwoPi;  // cut between b and c: a and b move up
  phi[o[1]] += kTwoPi;
  return b + kTwoPi - c <= kPi;
}

/// Footprint of triangle t from per-vertex (φ, h, r); false when t is not drawable (missing or axis
/// vertex, surrounding the axis).
bool footprint(const Eigen::Matrix3Xd& cc, const Matrix3Xi& tris, Eigen::Index t, Footprint& f) {
  for (int k = 0; k < 3; ++k) {
    const Eigen::Index v = tris(k, t);
    if (!std::isfinite(cc(0, v)) || !(cc(2, v) > 0.0)) return false;
    f.phi[k] = cc(0, v);
    f.h[k] = cc(1, v);
    f.r[k] = cc(2, v);
  }
  return unwrap(f.phi);
}

/// Twice the signed area of (a, b, c) in the image plane.
double cross2(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c) {
  return (b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x());
}

/// Image-plane barycentrics of q in (p0, p1, p2) with twice-area `area2` (non-zero).
Vector3d barycentric_2d(const Eigen::Matrix<double, 2, 3>& p, double area2, const Eigen::Vector2d& q) {
  const double l0 = cross2(p.col(1), p.col(2), q) / area2;
  const double l1 = cross2(p.col(2), p.col(0), q) / area2;
  return {l0, l1, 1.0 - l0 - l1};
}

bool inside(const Vector3d& l) { return l.minCoeff() >= -kInsideEps; }

/// Clamps tiny negative weights (edges included with a tolerance) and renormalises.
Vector3d clean(Vector3d l) {
  l = l.cwiseMax(0.0);
  const double s = l.sum();
  return s > 0.0 ? Vector3d(l / s) : Vector3d(1.0, 0.0, 0.0);
}

Status check_mesh(const mesh::Mesh& mesh) {
  const Eigen::Index n = mesh.num_vertices();
  if (mesh.has_colors() && mesh.colors.cols() != n) {
    return invalid_argument("param: the mesh has " + std::to_string(mesh.colors.cols()) + " colours for " +
                            std::to_string(n) + " vertices");
  }
  if (mesh.has_mask() && mesh.valid.size() != n) {
    return invalid_argument("param: the mesh's valid mask has " + std::to_string(mesh.valid.size()) +
                            " flags for " + std::to_string(n) + " vertices");
  }
  if (mesh.has_texture()) {
    const Status s = mesh::validate(*mesh.texture, mesh.num_triangles());
    if (!s.ok()) return invalid_argument("param: " + s.message());
  }
  for (Eigen::Index t = 0; t < mesh.num_triangles(); ++t) {
    for (int k = 0; k < 3; ++k) {
      const auto v = mesh.triangles(k, t);
      if (v < 0 || v >= n) {
        return invalid_argument("param: triangle " + std::to_string(t) + " refers to vertex " + std::to_string(v) +
                                " but the mesh has " + std::to_string(n));
      }
    }
  }
  return ok_status();
}

}  // namespace

double CylinderFrame::wrap_phi(double phi) const {
  const double c = 0.5 * (phi_min + phi_max);
  double d = phi - c;
  d -= kTwoPi * std::floor((d + kPi) / kTwoPi);
  return c + d;
}

CylCoord CylinderFrame::to_cylinder(const Vector3d& p) const {
  const double dx = p.x() - axis_x, dz = p.z() - axis_z;
  CylCoord c;
  c.r = std::hypot(dx, dz);
  c.h = p.y();
  c.phi = c.r > 0.0 ? wrap_phi(std::atan2(dx, dz)) : 0.5 * (phi_min + phi_max);
  return c;
}

Vector3d CylinderFrame::from_cylinder(const CylCoord& c) const {
  return {axis_x + c.r * std::sin(c.phi), c.h, axis_z + c.r * std::cos(c.phi)};
}

Eigen::Vector2d CylinderFrame::to_image(double phi, double h) const {
  return {(phi - phi_min) / phi_step() - 0.5, (h_max - h) / h_step() - 0.5};
}

Eigen::Vector2d CylinderFrame::from_image(const Eigen::Vector2d& xy) const {
  return {phi_min + (xy.x() + 0.5) * phi_step(), h_max - (xy.y() + 0.5) * h_step()};
}

Eigen::Vector2d CylinderFrame::project(const Vector3d& p) const {
  const CylCoord c = to_cylinder(p);
  return to_image(c.phi, c.h);
}

Status validate(const CylinderFrame& f) {
  const bool finite = std::isfinite(f.axis_x) && std::isfinite(f.axis_z) && std::isfinite(f.phi_min) &&
                      std::isfinite(f.phi_max) && std::isfinite(f.h_min) && std::isfinite(f.h_max);
  if (!finite) return invalid_argument("cylinder frame: a field is not finite");
  if (f.width < 1 || f.height < 1) {
    return invalid_argument("cylinder frame: width and height must be at least 1 (got " + std::to_string(f.width) +
                            " × " + std::to_string(f.height) + ")");
  }
  if (!(f.phi_min < f.phi_max) || f.phi_max - f.phi_min > kTwoPi * (1.0 + 1e-12)) {
    return invalid_argument("cylinder frame: phi_min < phi_max <= phi_min + 2π expected");
  }
  if (!(f.h_min < f.h_max)) return invalid_argument("cylinder frame: h_min < h_max expected");
  return ok_status();
}

StatusOr<CylinderFrame> frame_from_mesh(const mesh::Mesh& mesh, const FrameOptions& options) {
  if (options.width < 1 || options.height < 1) {
    return invalid_argument("frame options: width and height must be at least 1");
  }
  if (!(options.margin >= 0.0) || !std::isfinite(options.margin)) {
    return invalid_argument("frame options: margin must be finite and >= 0");
  }
  RMORPH_RETURN_IF_ERROR(check_mesh(mesh));
  std::vector<Eigen::Index> used;
  for (Eigen::Index i = 0; i < mesh.num_vertices(); ++i) {
    if (mesh.is_valid(i) && mesh.positions.col(i).allFinite()) used.push_back(i);
  }
  if (used.empty()) return invalid_argument("frame from mesh: the mesh has no observed finite vertex");

  CylinderFrame f;
  f.width = options.width;
  f.height = options.height;
  // Axis: given, or Kåsa's fit x² + z² + D x + E z + F = 0 on centred coordinates.
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (Eigen::Index i : used) mean += Eigen::Vector2d(mesh.positions(0, i), mesh.positions(2, i));
  mean /= static_cast<double>(used.size());
  Eigen::Vector2d axis = mean;
  if (options.axis) {
    axis = *options.axis;
  } else {
    Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
    Vector3d atb = Vector3d::Zero();
    double spread = 0.0;
    for (Eigen::Index i : used) {
      const double x = mesh.positions(0, i) - mean.x(), z = mesh.positions(2, i) - mean.y();
      const Vector3d a(x, z, 1.0);
      ata += a * a.transpose();
      atb -= a * (x * x + z * z);
      spread = std::max(spread, std::hypot(x, z));
    }
    const Eigen::LDLT<Eigen::Matrix3d> ldlt(ata);
    const Vector3d def = ldlt.solve(atb);
    const Eigen::Vector2d centre(-0.5 * def[0], -0.5 * def[1]);
    if (ldlt.info() == Eigen::Success && centre.allFinite() && centre.norm() < 1e3 * std::max(spread, 1e-300)) {
      axis = mean + centre;
    }
  }
  f.axis_x = axis.x();
  f.axis_z = axis.y();

  // φ range: the complement of the largest gap between the sorted φ of the vertices.
  std::vector<double> phi;
  double ylo = std::numeric_limits<double>::infinity(), yhi = -ylo;
  phi.reserve(used.size());
  for (Eigen::Index i : used) {
    const double dx = mesh.positions(0, i) - f.axis_x, dz = mesh.positions(2, i) - f.axis_z;
    if (dx != 0.0 || dz != 0.0) phi.push_back(std::atan2(dx, dz));
    ylo = std::min<double>(ylo, mesh.positions(1, i));
    yhi = std::max<double>(yhi, mesh.positions(1, i));
  }
  if (!(yhi > ylo)) return invalid_argument("frame from mesh: the mesh has no extent in y (h)");
  if (phi.empty()) return invalid_argument("frame from mesh: every vertex lies on the axis");
  std::sort(phi.begin(), phi.end());
  double gap = phi.front() + kTwoPi - phi.back(), lo = phi.front();  // the wrap gap
  for (std::size_t i = 1; i < phi.size(); ++i) {
    if (phi[i] - phi[i - 1] > gap) {
      gap = phi[i] - phi[i - 1];
      lo = phi[i];
    }
  }
  const double span = kTwoPi - gap;
  const double m = options.margin * span;
  if (span + 2.0 * m >= kTwoPi) {
    const double gap_mid = lo - 0.5 * gap;  // the seam sits in the middle of the largest gap
    f.phi_min = gap_mid;
    f.phi_max = gap_mid + kTwoPi;
  } else {
    f.phi_min = lo - m;
    f.phi_max = lo + span + m;
  }
  if (0.5 * (f.phi_min + f.phi_max) > kPi) {
    f.phi_min -= kTwoPi;
    f.phi_max -= kTwoPi;
  }
  const double mh = options.margin * (yhi - ylo);
  f.h_min = ylo - mh;
  f.h_max = yhi + mh;
  RMORPH_RETURN_IF_ERROR(validate(f));
  return f;
}

Eigen::Matrix3Xd cylinder_coordinates(const mesh::Mesh& mesh, const CylinderFrame& frame) {
  Eigen::Matrix3Xd cc(3, mesh.num_vertices());
  for (Eigen::Index i = 0; i < mesh.num_vertices(); ++i) {
    const Vector3d p = mesh.positions.col(i).cast<double>();
    if (!mesh.is_valid(i) || !p.allFinite()) {
      cc.col(i).setConstant(kNaN);
      continue;
    }
    const CylCoord c = frame.to_cylinder(p);
    cc.col(i) = Vector3d(c.phi, c.h, c.r);
  }
  return cc;
}

Eigen::Matrix2Xd project_vertices(const mesh::Mesh& mesh, const CylinderFrame& frame) {
  const Eigen::Matrix3Xd cc = cylinder_coordinates(mesh, frame);
  Eigen::Matrix2Xd xy(2, cc.cols());
  for (Eigen::Index i = 0; i < cc.cols(); ++i) {
    xy.col(i) = std::isfinite(cc(0, i)) ? frame.to_image(cc(0, i), cc(1, i)) : Eigen::Vector2d(kNaN, kNaN);
  }
  return xy;
}

namespace {

/// Draws every drawable triangle into `out` (triangle ids, barycentrics) with a max-r buffer, then fills
/// the channels. `drawable` receives one flag per triangle. With `sampler` (mesh.texture's, or null) a
/// textured triangle's pixels take the texture's colour and `texels_per_pixel` receives every triangle's
/// texels per image pixel (0 for those not drawn or untextured).
void draw(const mesh::Mesh& mesh, const Eigen::Matrix3Xd& cc, const RasterOptions& options,
          const mesh::TextureSampler* sampler, CylImage& out, std::vector<std::uint8_t>* drawable,
          std::vector<float>* texels_per_pixel) {
  const CylinderFrame& fr = out.frame;
  const int w = fr.width, ht = fr.height;
  const std::size_t npix = static_cast<std::size_t>(w) * static_cast<std::size_t>(ht);
  std::vector<double> depth(npix, -std::numeric_limits<double>::infinity());
  out.triangle.assign(npix, -1);
  out.barycentric = Matrix3Xf::Zero(3, static_cast<Eigen::Index>(npix));
  if (drawable) drawable->assign(static_cast<std::size_t>(mesh.num_triangles()), 0);
  const double turn = kTwoPi / fr.phi_step();  // one turn of φ in columns
  const double c_hi = 0.5 * (fr.phi_min + fr.phi_max) + kPi;

  // A textured mesh (`sampler`, of mesh.texture): each pixel's colour is read from the texture, averaged
  // over as many texels as the pixel covers (the triangle's texel area over its pixel area).
  if (sampler) texels_per_pixel->assign(static_cast<std::size_t>(mesh.num_triangles()), 0.0f);

  Footprint f;
  for (Eigen::Index t = 0; t < mesh.num_triangles(); ++t) {
    if (!footprint(cc, mesh.triangles, t, f)) continue;
    Eigen::Matrix<double, 2, 3> p;
    for (int k = 0; k < 3; ++k) p.col(k) = fr.to_image(f.phi[k], f.h[k]);
    const double area2 = cross2(p.col(0), p.col(1), p.col(2));
    if (!(std::abs(area2) > 2.0 * options.min_pixel_area)) continue;
    if (drawable) (*drawable)[static_cast<std::size_t>(t)] = 1;
    if (sampler) (*texels_per_pixel)[static_cast<std::size_t>(t)] = static_cast<float>(sampler->texels_per_unit(t, 0.5 * std::abs(area2)));
    const bool wraps = std::max({f.phi[0], f.phi[1], f.phi[2]}) > c_hi;
    for (int copy = 0; copy < (wraps ? 2 : 1); ++copy) {
      Eigen::Matrix<double, 2, 3> q = p;
      if (copy == 1) q.row(0).array() -= turn;
      const double xmin = q.row(0).minCoeff(), xmax = q.row(0).maxCoeff();
      const double ymin = q.row(1).minCoeff(), ymax = q.row(1).maxCoeff();
      const int x0 = std::max(0, static_cast<int>(std::ceil(xmin - 1e-9)));
      const int x1 = std::min(w - 1, static_cast<int>(std::floor(xmax + 1e-9)));
      const int y0 = std::max(0, static_cast<int>(std::ceil(ymin - 1e-9)));
      const int y1 = std::min(ht - 1, static_cast<int>(std::floor(ymax + 1e-9)));
      for (int y = y0; y <= y1; ++y) {
        for (int x = x0; x <= x1; ++x) {
          const Vector3d l = barycentric_2d(q, area2, Eigen::Vector2d(x, y));
          if (!inside(l)) continue;
          const Vector3d lc = clean(l);
          const double r = lc[0] * f.r[0] + lc[1] * f.r[1] + lc[2] * f.r[2];
          const std::size_t i = static_cast<std::size_t>(y) * static_cast<std::size_t>(w) + static_cast<std::size_t>(x);
          if (r > depth[i]) {
            depth[i] = r;
            out.triangle[i] = static_cast<std::int32_t>(t);
            out.barycentric.col(static_cast<Eigen::Index>(i)) = lc.cast<float>();
          }
        }
      }
    }
  }

  out.image = Image::zeros(w, ht, 4);
  const bool colour = mesh.has_colors();
  for (std::size_t i = 0; i < npix; ++i) {
    const std::int32_t t = out.triangle[i];
    if (t < 0) continue;
    out.image.mask[i] = 1;
    const Vector3d l = out.barycentric.col(static_cast<Eigen::Index>(i)).cast<double>();
    double r = 0.0;
    Vector3d rgb = Vector3d::Zero();
    for (int k = 0; k < 3; ++k) {
      const Eigen::Index v = mesh.triangles(k, t);
      r += l[k] * cc(2, v);
      if (colour) rgb += l[k] * mesh.colors.col(v).cast<double>();
    }
    if (sampler) {
      if (const auto c = sampler->color(t, l, (*texels_per_pixel)[static_cast<std::size_t>(t)])) rgb = c->cast<double>();
    }
    out.image.data[i] = static_cast<float>(r);
    for (int c = 0; c < 3; ++c) out.image.data[static_cast<std::size_t>(c + 1) * npix + i] = static_cast<float>(rgb[c]);
  }
}

}  // namespace

StatusOr<CylImage> rasterize(const mesh::Mesh& mesh, const CylinderFrame& frame, const RasterOptions& options) {
  RMORPH_RETURN_IF_ERROR(validate(frame));
  RMORPH_RETURN_IF_ERROR(check_mesh(mesh));
  CylImage out;
  out.frame = frame;
  std::optional<mesh::TextureSampler> sampler;
  std::vector<float> texels_per_pixel;
  if (mesh.has_texture()) {
    RMORPH_ASSIGN_OR_RETURN(sampler, mesh::TextureSampler::build(mesh.texture));
  }
  draw(mesh, cylinder_coordinates(mesh, frame), options, sampler ? &*sampler : nullptr, out, nullptr, &texels_per_pixel);
  return out;
}

StatusOr<Parameterization> Parameterization::build(const mesh::Mesh& mesh, const CylinderFrame& frame,
                                                   const RasterOptions& options) {
  RMORPH_RETURN_IF_ERROR(validate(frame));
  RMORPH_RETURN_IF_ERROR(check_mesh(mesh));
  Parameterization p;
  p.cyl_.frame = frame;
  p.cyl_coords_ = cylinder_coordinates(mesh, frame);
  if (mesh.has_texture()) {
    RMORPH_ASSIGN_OR_RETURN(p.texture_, mesh::TextureSampler::build(mesh.texture));
  }
  draw(mesh, p.cyl_coords_, options, p.texture_ ? &*p.texture_ : nullptr, p.cyl_, &p.drawable_, &p.texels_per_pixel_);
  p.positions_ = mesh.positions;
  p.colors_ = mesh.colors;
  p.triangles_ = mesh.triangles;
  p.tri_xy_.setConstant(6, mesh.num_triangles(), kNaN);
  Footprint f;
  for (Eigen::Index t = 0; t < mesh.num_triangles(); ++t) {
    if (p.drawable_[static_cast<std::size_t>(t)] == 0 || !footprint(p.cyl_coords_, p.triangles_, t, f)) continue;
    for (int k = 0; k < 3; ++k) p.tri_xy_.block<2, 1>(2 * k, t) = frame.to_image(f.phi[k], f.h[k]);
  }

  // Edge neighbours: sort (min vertex, max vertex, triangle, edge) records and pair equal keys. An edge
  // shared by more than two triangles (non-manifold) links consecutive ones only.
  struct EdgeRec {
    std::int64_t key;
    std::int32_t tri;
    std::int32_t edge;
  };
  const Eigen::Index nf = mesh.num_triangles();
  std::vector<EdgeRec> edges;
  edges.reserve(static_cast<std::size_t>(3 * nf));
  const std::int64_t n = mesh.num_vertices();
  for (Eigen::Index t = 0; t < nf; ++t) {
    for (int k = 0; k < 3; ++k) {
      const std::int64_t a = mesh.triangles(k, t), b = mesh.triangles((k + 1) % 3, t);
      edges.push_back({std::min(a, b) * n + std::max(a, b), static_cast<std::int32_t>(t), k});
    }
  }
  std::sort(edges.begin(), edges.end(), [](const EdgeRec& a, const EdgeRec& b) { return a.key < b.key; });
  p.neighbours_.assign(static_cast<std::size_t>(3 * nf), -1);
  for (std::size_t i = 1; i < edges.size(); ++i) {
    if (edges[i].key != edges[i - 1].key) continue;
    const EdgeRec& a = edges[i - 1];
    const EdgeRec& b = edges[i];
    auto& na = p.neighbours_[static_cast<std::size_t>(3 * a.tri + a.edge)];
    auto& nb = p.neighbours_[static_cast<std::size_t>(3 * b.tri + b.edge)];
    if (na < 0) na = b.tri;
    if (nb < 0) nb = a.tri;
  }
  return p;
}

std::optional<Eigen::Matrix<double, 2, 3>> Parameterization::triangle_in_image(Eigen::Index t,
                                                                               const Eigen::Vector2d& near) const {
  if (t < 0 || t >= triangles_.cols() || drawable_[static_cast<std::size_t>(t)] == 0) return std::nullopt;
  Eigen::Matrix<double, 2, 3> p;
  for (int k = 0; k < 3; ++k) p.col(k) = tri_xy_.block<2, 1>(2 * k, t);
  const double turn = kTwoPi / cyl_.frame.phi_step();
  const double cx = p.row(0).mean();
  const double shift = turn * std::round((near.x() - cx) / turn);
  p.row(0).array() += shift;
  return p;
}

bool Parameterization::contains(Eigen::Index t, const Eigen::Vector2d& xy, Vector3d* bary) const {
  const auto p = triangle_in_image(t, xy);
  if (!p) return false;
  const double area2 = cross2(p->col(0), p->col(1), p->col(2));
  const Vector3d l = barycentric_2d(*p, area2, xy);
  if (!inside(l)) return false;
  *bary = clean(l);
  return true;
}

std::optional<SurfacePoint> Parameterization::inverse(const Eigen::Vector2d& xy) const {
  if (!xy.allFinite()) return std::nullopt;
  const int w = cyl_.frame.width, ht = cyl_.frame.height;
  // Nearest pixel, clamped to the image (a position just outside may still lie in an edge triangle).
  const double fx = std::clamp(std::round(xy.x()), 0.0, static_cast<double>(w - 1));
  const double fy = std::clamp(std::round(xy.y()), 0.0, static_cast<double>(ht - 1));
  const int cx = static_cast<int>(fx), cy = static_cast<int>(fy);
  std::array<std::int32_t, 9 * 4> cand{};
  int nc = 0;
  auto add = [&](std::int32_t t) {
    if (t < 0) return;
    for (int i = 0; i < nc; ++i) {
      if (cand[static_cast<std::size_t>(i)] == t) return;
    }
    if (nc < static_cast<int>(cand.size())) cand[static_cast<std::size_t>(nc++)] = t;
  };
  for (int y = std::max(0, cy - 1); y <= std::min(ht - 1, cy + 1); ++y) {
    for (int x = std::max(0, cx - 1); x <= std::min(w - 1, cx + 1); ++x) {
      const std::int32_t t = cyl_.triangle[static_cast<std::size_t>(y) * static_cast<std::size_t>(w) + static_cast<std::size_t>(x)];
      if (t < 0) continue;
      add(t);
      for (int k = 0; k < 3; ++k) add(neighbours_[static_cast<std::size_t>(3 * t + k)]);
    }
  }
  std::optional<SurfacePoint> best;
  for (int i = 0; i < nc; ++i) {
    const std::int32_t t = cand[static_cast<std::size_t>(i)];
    Vector3d l;
    if (!contains(t, xy, &l)) continue;
    double r = 0.0;
    Vector3d x = Vector3d::Zero();
    for (int k = 0; k < 3; ++k) {
      const Eigen::Index v = triangles_(k, t);
      r += l[k] * cyl_coords_(2, v);
      x += l[k] * positions_.col(v).cast<double>();
    }
    if (!best || r > best->r) {
      best = SurfacePoint{t, l, x, r};
    }
  }
  return best;
}

std::optional<Vector3f> Parameterization::color(const SurfacePoint& point) const {
  const Eigen::Index t = point.triangle;
  if (t < 0 || t >= triangles_.cols()) return std::nullopt;
  if (texture_) {
    if (auto c = texture_->color(t, point.barycentric, texels_per_pixel_[static_cast<std::size_t>(t)])) return c;
  }
  if (colors_.cols() == 0) return std::nullopt;
  Vector3d c = Vector3d::Zero();
  for (int k = 0; k < 3; ++k) c += point.barycentric[k] * colors_.col(triangles_(k, t)).cast<double>();
  return c.cast<float>();
}

}  // namespace rmorph::param
