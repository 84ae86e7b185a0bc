// The cylindrical parameterisation of the paper's sec. 2.1 (DESIGN.md §1): a surface point x becomes
// (φ, h, r) with φ = atan2(x − a_x, z − a_z) (0 at the nose, the seam φ = ±π at the back of the head),
// h = y, r = sqrt((x − a_x)² + (z − a_z)²) about a vertical axis through (a_x, ·, a_z), and a mesh becomes
// the image I(φ, h) = (r, R, G, B) with a coverage mask (param/image.hpp) plus, for every covered pixel,
// the triangle and barycentric coordinates under it: samples of the inverse map ψ⁻¹ from image positions
// back to the surface.
//
// Image coordinates follow param/image.hpp: pixel centres at integers, column x grows with φ, row y grows
// with decreasing h. The frame's ranges are those of the pixel edges: x = −0.5 is φ_min, x = width − 0.5
// is φ_max, y = −0.5 is h_max and y = height − 0.5 is h_min.
//
// The image is the piecewise-linear interpolant, over the mesh's triangles drawn in the (φ, h) plane, of
// the vertex values (r, R, G, B): at an image position inside a triangle with image-plane barycentric
// coordinates λ, r = Σ λᵢ rᵢ and the surface point is Σ λᵢ xᵢ, a point exactly on the triangle. Where
// the mesh has a texture (mesh/texture.hpp) the colour is instead the texture's at Σ λᵢ uvᵢ, averaged
// over the texels the pixel covers, so the image carries the scan's colour detail between its vertices. Its own
// projection has the position's h exactly and its φ up to the chord–arc difference of the triangle,
// O((edge / r)²) radians (about 1e-4 rad for a 3 mm edge at r = 8 cm).
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include "rmorph/common/eigen.hpp"
#include "rmorph/common/status.hpp"
#include "rmorph/mesh/mesh.hpp"
#include "rmorph/param/image.hpp"

namespace rmorph::param {

/// Cylinder coordinates of a point: φ in radians, h and r in the mesh's unit.
struct CylCoord {
  double phi = 0.0;
  double h = 0.0;
  double r = 0.0;
};

/// The cylinder and the image grid over it. The φ and h ranges are fixed by the reference mesh, so that
/// all scans of one model share them (build one with `frame_from_mesh`, or fill the fields and call
/// `validate`). Requirements: width, height >= 1; φ_min < φ_max <= φ_min + 2π; h_min < h_max; all finite.
struct CylinderFrame {
  double axis_x = 0.0;  ///< x of the vertical axis (mesh unit)
  double axis_z = 0.0;  ///< z of the vertical axis (mesh unit)
  double phi_min = -3.141592653589793;  ///< radians, left edge of column 0
  double phi_max = 3.141592653589793;   ///< radians, right edge of column width − 1
  double h_min = -1.0;  ///< bottom edge of row height − 1 (mesh unit)
  double h_max = 1.0;   ///< top edge of row 0 (mesh unit)
  int width = 256;      ///< columns (φ samples)
  int height = 256;     ///< rows (h samples)

  /// Radians per column.
  [[nodiscard]] double phi_step() const { return (phi_max - phi_min) / width; }
  /// Mesh units per row.
  [[nodiscard]] double h_step() const { return (h_max - h_min) / height; }
  /// φ brought into [c − π, c + π) with c the centre of the φ range: the representative the image uses.
  [[nodiscard]] double wrap_phi(double phi) const;

  /// (φ, h, r) of a point (any φ from atan2, in (−π, π], then wrapped by `wrap_phi`). A point on the axis
  /// gets r = 0 and φ = the range centre.
  [[nodiscard]] CylCoord to_cylinder(const Vector3d& p) const;
  /// The point at (φ, h, r).
  [[nodiscard]] Vector3d from_cylinder(const CylCoord& c) const;
  /// Image position (x, y) of (φ, h); φ is taken as given (not wrapped), so a caller may unwrap.
  [[nodiscard]] Eigen::Vector2d to_image(double phi, double h) const;
  /// (φ, h) of image position (x, y) (any real position; outside the image gives φ, h outside the ranges).
  [[nodiscard]] Eigen::Vector2d from_image(const Eigen::Vector2d& xy) const;
  /// Image position of a 3D point: to_image(to_cylinder(p)).
  [[nodiscard]] Eigen::Vector2d project(const Vector3d& p) const;
};

/// kInvalidArgument naming the field when a frame breaks the requirements above.
Status validate(const CylinderFrame& frame);

/// How `frame_from_mesh` places the cylinder.
struct FrameOptions {
  int width = 256;   ///< columns (default 256)
  int height = 256;  ///< rows (default 256)
  /// Axis (x, z). Default: unset, the least-squares circle through the (x, z) of the observed vertices
  /// (Kåsa's algebraic fit); when that fit fails (vertices on a line) the centroid of their (x, z).
  std::optional<Eigen::Vector2d> axis;
  /// Margin added on each side of the φ and h ranges, as a fraction of each range (default 0.02). The φ
  /// range never exceeds 2π.
  double margin = 0.02;
};

/// The frame of a reference mesh: axis per `options.axis`, φ range = the smallest arc holding the φ of
/// all observed vertices (the seam goes into the largest empty gap of φ), h range = the observed y range,
/// both widened by the margin. Errors: kInvalidArgument for a mesh with no observed finite vertex, a
/// width/height < 1, a negative or non-finite margin, or a zero h range.
StatusOr<CylinderFrame> frame_from_mesh(const mesh::Mesh& mesh, const FrameOptions& options = {});

/// (φ, h, r) of every vertex as a 3×n matrix (rows φ, h, r), φ wrapped by the frame; columns of missing or
/// non-finite vertices are NaN.
Eigen::Matrix3Xd cylinder_coordinates(const mesh::Mesh& mesh, const CylinderFrame& frame);

/// Image positions (x, y) of every vertex, 2×n (the reference vertices' positions p of DESIGN.md §1);
/// NaN for missing or non-finite vertices. Positions may fall outside the image.
Eigen::Matrix2Xd project_vertices(const mesh::Mesh& mesh, const CylinderFrame& frame);

/// A mesh drawn into a frame: the image (channel 0 r, channels 1–3 linear R, G, B — from the texture
/// where a triangle has one, else the vertex colours, 0 when the mesh has neither), its mask, and per pixel the triangle and barycentric coordinates under the pixel centre
/// (the ψ⁻¹ samples). Pixel index i = y·width + x.
struct CylImage {
  CylinderFrame frame;
  Image image;                         ///< 4 channels: r, R, G, B
  std::vector<std::int32_t> triangle;  ///< pixels values: triangle index, −1 where not covered
  Matrix3Xf barycentric;               ///< 3 × pixels: weights of the triangle's corners (0 where not covered)

  static constexpr int kR = 0;  ///< channel of r
  static constexpr int kRed = 1, kGreen = 2, kBlue = 3;
};

/// What `rasterize` draws.
struct RasterOptions {
  /// A triangle whose (φ, h) footprint has an area below this (in square pixels) is skipped as degenerate
  /// (default 1e-12).
  double min_pixel_area = 1e-12;
};

/// Rasterises `mesh` into `frame` (DESIGN.md §1; paper sec. 2.1). A pixel is covered when its centre lies
/// in some drawable triangle's (φ, h) footprint (edges included); where several triangles cover it (layers,
/// e.g. the nose over the cheek seen from the axis) the one with the largest interpolated r wins.
/// Triangles crossing the seam (corners' φ more than π apart) are unwrapped and drawn on both sides of
/// the image where the range reaches; triangles that still span more than π (they surround the axis),
/// touch a missing (mesh.valid) or non-finite vertex or a vertex on the axis, or are degenerate in
/// (φ, h), are not drawn. O(f + covered pixels). Errors: kInvalidArgument for an invalid frame, colours
/// present but not 3×n, or a triangle index out of range.
StatusOr<CylImage> rasterize(const mesh::Mesh& mesh, const CylinderFrame& frame, const RasterOptions& options = {});

/// A surface point found by ψ⁻¹.
struct SurfacePoint {
  Eigen::Index triangle = -1;              ///< index into the mesh's triangles
  Vector3d barycentric = Vector3d::Zero();  ///< weights of the triangle's corners, sum 1, each in [0, 1]
  Vector3d point = Vector3d::Zero();       ///< Σ bᵢ xᵢ, on the triangle (mesh unit)
  double r = 0.0;                          ///< Σ bᵢ rᵢ, the image's r there
};

/// The mesh and its cylindrical image together, for ψ⁻¹ at any continuous image position. Keeps a copy
/// of the mesh's positions and triangles (so the mesh may go away). Const queries are thread-safe.
class Parameterization {
 public:
  /// Rasterises `mesh` (see `rasterize`) and prepares ψ⁻¹. Errors: those of `rasterize`.
  static StatusOr<Parameterization> build(const mesh::Mesh& mesh, const CylinderFrame& frame,
                                          const RasterOptions& options = {});

  [[nodiscard]] const CylImage& cyl() const { return cyl_; }
  [[nodiscard]] const Image& image() const { return cyl_.image; }
  [[nodiscard]] const CylinderFrame& frame() const { return cyl_.frame; }

  /// ψ⁻¹ at image position (x, y) (sub-pixel): the drawable triangle whose (φ, h) footprint contains the
  /// position and, among several, the one with the largest r (the rasterisation's rule), with the exact
  /// image-plane barycentric coordinates of the position in it — not a blend of pixel samples. Candidates
  /// are the triangles recorded at the 3×3 pixels around the position and their edge neighbours in the
  /// mesh, so a sliver that covers no pixel centre and touches no recorded triangle is not found.
  /// Returns nullopt where no candidate contains the position (uncovered, a hole, off the image).
  [[nodiscard]] std::optional<SurfacePoint> inverse(const Eigen::Vector2d& xy) const;
  /// The mesh's colour at a surface point of it (linear RGB): its texture there, averaged over about one
  /// image pixel's texels, where the triangle has a texture image; else the vertex colours interpolated;
  /// nullopt when the mesh has neither.
  [[nodiscard]] std::optional<Vector3f> color(const SurfacePoint& point) const;

  /// The drawable triangle t's corner image positions (unwrapped so the triangle is contiguous, and
  /// shifted by a whole turn to lie nearest `near`), or nullopt when t is not drawable.
  [[nodiscard]] std::optional<Eigen::Matrix<double, 2, 3>> triangle_in_image(Eigen::Index t,
                                                                            const Eigen::Vector2d& near) const;

 private:
  Parameterization() = default;
  [[nodiscard]] bool contains(Eigen::Index t, const Eigen::Vector2d& xy, Vector3d* bary) const;

  CylImage cyl_;
  Matrix3Xf positions_;
  Matrix3Xf colors_;                    // the mesh's vertex colours (3×0 for none)
  std::optional<mesh::TextureSampler> texture_;
  std::vector<float> texels_per_pixel_;  // per triangle, for texture_
  Matrix3Xi triangles_;
  Eigen::Matrix3Xd cyl_coords_;      // per vertex φ (wrapped), h, r; NaN where missing
  std::vector<std::uint8_t> drawable_;  // per triangle
  Eigen::Matrix<double, 6, Eigen::Dynamic> tri_xy_;  // per drawable triangle its unwrapped corner image positions
  std::vector<std::int32_t> neighbours_;  // 3 per triangle: across edge (k, k+1), −1 at a boundary
};

}  // namespace rmorph::param
