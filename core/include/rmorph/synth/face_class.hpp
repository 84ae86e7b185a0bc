// The face class of the ground-truth generator (`rmorph synth`): a reference head surface in reference
// topology and a linear generative model of identity with a known number of true modes and known
// variances, for shape and for per-vertex colour:
//
//   S = s̄ + Σᵢ αᵢ·Cₛᵢ,   T = clamp(t̄ + Σⱼ βⱼ·Cₜⱼ, 0, 1),   αᵢ, βⱼ ~ N(0, 1),
//
// with orthogonal columns, so the true component variances are λᵢ = ‖Cₛᵢ‖² (descending). Units: metres
// (the generator's unit); colours linear RGB. Frame: DESIGN.md §1 (+Y up, +Z out of the face).
//
// Sources: "procedural" (default; works with no data): the linearisation of `simple_face` at its mean,
// orthogonalised; "ict": the ICT-FaceKit identity model (../shared/data/ict-face/, converted cm → m) with
// the procedural colour mapped onto it through its landmarks.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "rmorph/common/eigen.hpp"
#include "rmorph/common/status.hpp"
#include "rmorph/mesh/mesh.hpp"

namespace rmorph::synth {

/// Feature positions in the class's 2D resampling domain `FaceClass::uv` (metres), used to place holes.
struct FaceLandmarks {
  Eigen::Vector2d eye_left{0, 0}, eye_right{0, 0};
  Eigen::Vector2d nostril_left{0, 0}, nostril_right{0, 0};
  Eigen::Vector2d nose_tip{0, 0}, mouth{0, 0}, chin{0, 0};
  double eye_radius = 0.015;  ///< metres, about half an eye socket's width
};

struct FaceClass {
  std::string source;          ///< "procedural" or "ict"
  mesh::Mesh reference;        ///< the mean face s̄, t̄ in reference topology: metres, linear RGB, CCW triangles
  MatrixXf shape_modes;        ///< 3n × kₛ, x y z interleaved per vertex, metres; orthogonal columns
  VectorXd shape_variances;    ///< kₛ values ‖Cₛᵢ‖² (m²), descending: the true variances
  MatrixXf color_modes;        ///< 3n × kₜ, linear RGB; orthogonal columns
  VectorXd color_variances;    ///< kₜ values ‖Cₜⱼ‖², descending
  /// 2×n cylindrical coordinates (φ·0.09 m, h in m; φ = atan2(x, z − axis_z)) of the reference vertices:
  /// the domain a scan resamples (a cylindrical range scanner's grid, as in the paper's data).
  Eigen::Matrix2Xf uv;
  double axis_z = 0.0;  ///< z of the cylinder axis (metres); a scan sees the surface farthest from it
  /// Triangles a scan may sample (f flags; 0 excludes, e.g. the back of the ICT head).
  MaskX scannable;
  FaceLandmarks landmarks;

  [[nodiscard]] Eigen::Index num_vertices() const { return reference.num_vertices(); }
  [[nodiscard]] int shape_components() const { return static_cast<int>(shape_modes.cols()); }
  [[nodiscard]] int color_components() const { return static_cast<int>(color_modes.cols()); }

  /// The face for coefficients `alpha` (kₛ) and `beta` (kₜ), each ~N(0, 1); shorter vectors are
  /// zero-padded, longer ones truncated. Colours are clamped to [0, 1]. Reference topology, metres.
  [[nodiscard]] mesh::Mesh instance(const VectorXd& alpha, const VectorXd& beta) const;
};

struct ProceduralClassOptions {
  int columns = 128;  ///< reference grid samples in φ (default 128); at least 8
  int rows = 128;     ///< reference grid samples in h (default 128); at least 8
};

/// The procedural class: reference = simple_face at zero coefficients on a columns × rows grid; shape
/// modes = the orthogonalised Jacobian of simple_face with respect to its 12 shape coefficients (so 12
/// true modes), colour modes likewise for its 6 colour coefficients. Errors: none for valid options
/// (kInvalidArgument for a grid smaller than 8 × 8).
StatusOr<FaceClass> procedural_face_class(const ProceduralClassOptions& options = {});

struct IctClassOptions {
  int modes = 0;  ///< identity modes kept, the first ones (default 0: all the file has, 100)
};

/// The ICT class from the bytes of `ict_face_identity.bin` (format in its README: "ICTFACE1", counts,
/// neutral, triangles, modes; centimetres, converted to metres here) or of its packed face part
/// (`pack_ict_face`: "ICTFACEQ", the project's embedded copy). Its modes are already scaled and
/// orthogonal over the whole head; those of the packed face part are rotated to the face part's own
/// principal axes (orthogonal again, the same distribution of faces); colour is the procedural one. Only the face part (vertices below 9409) is scannable.
/// Errors (kInvalidData, naming `name`): wrong magic, truncated, counts that do not match the bytes or
/// the landmark table (11,248 vertices expected, 9,409 for the packed face), indices out of range,
/// non-finite values.
StatusOr<FaceClass> ict_face_class(std::span<const std::uint8_t> bytes, const std::string& name,
                                   const IctClassOptions& options = {});

/// The face part of an "ICTFACE1" file, packed small enough to ship with the project (the default model's
/// source, tools/default-model/): vertices 0..9408 (the face; the back of the head and the neck dropped),
/// the triangles among them, and the first `modes` identity modes (0: all), each quantized to int16 with
/// its own scale (step = max |coordinate| / 32767, under 1 µm for ICT's modes). Layout, little-endian:
/// "ICTFACEQ", uint32 n_vertices, n_triangles, n_modes; float32 neutral n_vertices×3 (cm); uint16
/// triangles n_triangles×3; per mode: float32 scale (cm), int16 n_vertices×3 (value = scale · q).
/// Errors: those of ict_face_class for the input.
StatusOr<std::vector<std::uint8_t>> pack_ict_face(std::span<const std::uint8_t> bytes, const std::string& name,
                                                  int modes);

}  // namespace rmorph::synth
