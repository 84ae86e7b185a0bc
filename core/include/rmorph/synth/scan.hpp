// Simulated scans of a FaceClass with their ground truth (DESIGN.md §8). A scan is a new triangle mesh
// with its own tessellation: a jittered grid of varying density, rotated at random in the class's
// cylindrical (φ, h) domain — the grid a cylindrical range scanner delivers — mapped onto the outermost
// reference surface under each sample, triangulated along the shorter 3D diagonal with an edge-length
// filter (grazing surfaces break up as in real scanners). Then holes (eyes, nostrils, under the chin,
// specular dropouts) and artificial boundaries (forehead, sides of the head) remove a given fraction of
// its vertices, noise moves vertices along the normal (plus outlier spikes), colour noise is added, and a
// random similarity (rotation, translation, scale, unit) misplaces it.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "rmorph/common/eigen.hpp"
#include "rmorph/common/status.hpp"
#include "rmorph/mesh/mesh.hpp"
#include "rmorph/synth/face_class.hpp"

namespace rmorph::synth {

struct ScanOptions {
  int min_vertices = 5000;     ///< fewest scan vertices (after holes), drawn uniformly per scan; >= 100
  int max_vertices = 60000;    ///< most scan vertices; >= min_vertices, <= 2,000,000
  double missing = 0.2;        ///< fraction of the complete scan's vertices removed by holes and cuts, [0, 0.6]
  double rotate_deg = 15.0;    ///< largest rotation angle (degrees, about a uniform random axis), [0, 180]
  double translate_m = 0.05;   ///< largest translation (metres of the face frame, uniform in a ball), >= 0
  double scale_jitter = 0.03;  ///< scale drawn uniformly in [1 − j, 1 + j], [0, 0.5)
  double unit_factor = 1000.0; ///< scan units per metre (1000: millimetres, 100: cm, 1: m), > 0
  double noise_mm = 0.2;       ///< Gaussian noise along the normal, millimetres of the face, >= 0
  double outlier_fraction = 0.001;  ///< fraction of vertices moved by an outlier spike, [0, 0.1]
  double outlier_mm = 5.0;     ///< spike length scale (mm): ±U(0.5, 1.5)·outlier_mm along the normal
  double color_noise = 0.01;   ///< Gaussian noise on each linear RGB channel, [0, 1]
  /// The true shape coefficients are drawn N(0, 1) and multiplied by this (default 1; [0, 5]): 2 gives a
  /// caricature of a face of the class, twice as far from its mean, which a model learnt from the
  /// class's ordinary faces represents less well.
  double exaggerate = 1.0;
  /// Texels per side of the scan's texture image (default 0: none, vertex colours only; at most 8192).
  /// With a texture the scan is a textured mesh as photographic scanners write it: one image over the
  /// class's (φ, h) domain (the scan's own cylindrical texture, as a Cyberware scanner's), every vertex
  /// at its (φ, h) in it; the image holds the face's colour, the surface detail below and colour noise
  /// per texel, and the vertex colours are the image's at the vertices.
  int texture_size = 0;
  /// Strength of the surface detail in the texture (default 1; 0 none; at most 4): pores (value noise,
  /// 0.8 mm cells), freckles (about one per 8 mm square, 0.6–1.4 mm), a dozen moles (1.5–2.5 mm) and the
  /// brows above the eyes. The detail is fixed to the surface: a function of the point's place in the
  /// class's (φ, h) domain, the same in every scan of the class, so the same pore lies on the same
  /// surface point of every face (detail that lies between the vertices of any model).
  double detail = 1.0;
};

/// Checks ranges; kInvalidArgument naming the option otherwise.
Status validate(const ScanOptions& options);

struct Scan {
  mesh::Mesh mesh;  ///< the scan in its own frame and unit: positions, linear RGB colours, CCW triangles
  /// Per scan vertex the reference surface point it samples: triangle index into the class's reference
  /// triangles, and barycentric coordinates (3×m, summing to 1) of that triangle's three corners.
  std::vector<std::int32_t> ref_triangle;
  Matrix3Xf barycentric;
  std::vector<std::uint8_t> outlier;  ///< m flags: 1 where an outlier spike moved the vertex
  VectorXd shape_coefficients;        ///< the true α (kₛ)
  VectorXd color_coefficients;        ///< the true β (kₜ)
  /// The true similarity: x_scan = unit_factor · (scale · R · x_face + t), x_face in metres.
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Vector3d translation = Vector3d::Zero();  ///< t, metres
  double scale = 1.0;
  double unit_factor = 1.0;
  mesh::Mesh face;  ///< the complete true face in reference topology (face frame, metres, no noise)
  Eigen::Index complete_vertices = 0;  ///< vertices of the scan before holes and cuts
  double missing_fraction = 0.0;       ///< achieved: 1 − m / complete_vertices
  double noise_m = 0.0;                ///< noise standard deviation applied, metres of the face

  /// 4×4 matrix of the similarity above (face metres → scan units).
  [[nodiscard]] Eigen::Matrix4d transform() const;
};

/// One scan of a face drawn from `face_class` with Rng(seed): the same seed gives the same scan on every
/// platform. Errors: kInvalidArgument for bad options; kInvalidData when the class samples fewer than
/// 100 vertices (a degenerate class).
StatusOr<Scan> make_scan(const FaceClass& face_class, const ScanOptions& options, std::uint64_t seed);

/// What `make_registered_example` does to a face in reference topology.
struct ExampleOptions {
  double missing = 0.3;       ///< fraction of the reference's vertices marked missing (holes and cuts as
                              ///< make_scan's: eyes, nostrils, forehead, chin, sides, dropouts), [0, 0.6]
  double noise_mm = 0.2;      ///< Gaussian noise along the vertex normal, millimetres of the face (default 0.2), >= 0
  double color_noise = 0.01;  ///< Gaussian noise on each linear RGB channel (default 0.01), [0, 1]
};

/// A registered example as a correspondence step delivers it: a face drawn from `face_class` with Rng(seed)
/// (every mode's coefficient ~N(0, 1)), in reference topology and the class's frame (metres), with noise
/// along the normal and the vertices of holes and cuts marked missing (`valid` = 0; candidates are all
/// vertices a triangle uses, the scannable region or not; vertices of no triangle stay missing). The complete true face is `truth` when given. Errors:
/// kInvalidArgument for options out of range or a class whose sizes disagree.
StatusOr<mesh::Mesh> make_registered_example(const FaceClass& face_class, const ExampleOptions& options,
                                            std::uint64_t seed, mesh::Mesh* truth = nullptr);

/// The seed of scan `index` of a data set with seed `seed` (a splitmix64 mix of the two).
std::uint64_t scan_seed(std::uint64_t seed, std::uint64_t index);

/// The true positions of `truth` points on `face` (reference topology): Σₖ bₖ·p(triangle corner k), 3×m.
Matrix3Xf truth_points(const mesh::Mesh& face, const std::vector<std::int32_t>& ref_triangle,
                       const Matrix3Xf& barycentric);

/// The true positions in a scan's frame of the points a reference scan's vertices sample: face (the scan's
/// true face, class reference topology, metres) at (ref_triangle, barycentric) of the reference's truth,
/// mapped by `transform` (the scan's Scan::transform(): metres → scan units). 3 × m, scan units.
Matrix3Xf true_positions_in_scan(const mesh::Mesh& face, const Eigen::Matrix4d& transform,
                                 const std::vector<std::int32_t>& ref_triangle, const Matrix3Xf& barycentric);

/// The baseline correspondence a learnt one is measured against: every vertex of `reference` (a scan in
/// its own frame, whose true transform is `reference_transform`) put into `scan`'s frame by the true
/// poses (scan_transform · reference_transform⁻¹: rigid, with the scale of both) and sent to its closest
/// point on `scan` — no model, no fit. Returns the reference's topology in the scan's frame and unit;
/// `valid` 0 where no scan point lies within `gate` (scan units: holes, beyond the scan's edge).
/// Errors: kInvalidArgument when `scan` has no observed triangle.
StatusOr<mesh::Mesh> closest_in_true_pose(const mesh::Mesh& reference, const Eigen::Matrix4d& reference_transform,
                                          const mesh::Mesh& scan, const Eigen::Matrix4d& scan_transform, double gate);

/// The per-vertex truth sidecar (`*.truth.bin`), little-endian: magic "RMSYNTH1", uint32 m, then m records
/// {uint32 reference triangle, float32 b0, b1, b2}, then m uint8 outlier flags.
std::vector<std::uint8_t> truth_binary(const Scan& scan);

struct ScanTruth {
  std::vector<std::int32_t> ref_triangle;
  Matrix3Xf barycentric;
  std::vector<std::uint8_t> outlier;
};
/// Parses `truth_binary` bytes. Errors (kInvalidData, naming `name`): bad magic, truncated or sizes that
/// do not match, barycentrics not finite.
StatusOr<ScanTruth> parse_truth_binary(std::span<const std::uint8_t> bytes, const std::string& name);

}  // namespace rmorph::synth
