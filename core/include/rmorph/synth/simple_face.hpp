// A simple procedural face generator: the procedural face class (face_class.hpp) linearises it, and
// tests build models of faces that look like faces from it. (The ground-truth scan generator with its
// own tessellations, holes, poses and noise is `rmorph synth`; this is its small precursor.)
//
// Geometry: a grid over the cylinder of DESIGN.md §1 (φ = atan2(x, z) from −φ_max to φ_max, h = y), the
// radius r(φ, h) an elliptic head section plus smooth features (nose, brows, eye sockets, cheeks, lips,
// chin, jaw). Identity = kShapeModes coefficients ~N(0, 1) scaling feature sizes and positions, and
// kColorModes coefficients ~N(0, 1) for skin tone, redness, lips, brows, eyes. Units: metres (a head is
// about 0.15 m wide); colours linear RGB.
#pragma once

#include <cstdint>

#include "rmorph/common/eigen.hpp"
#include "rmorph/common/progress.hpp"
#include "rmorph/common/status.hpp"
#include "rmorph/mesh/mesh.hpp"
#include "rmorph/model/morphable_model.hpp"

namespace rmorph::synth {

inline constexpr int kShapeModes = 12;  ///< identity shape parameters of simple_face
inline constexpr int kColorModes = 6;   ///< identity colour parameters of simple_face

struct SimpleFaceOptions {
  int columns = 96;  ///< grid samples in φ (default 96: 3.3 mm apart at the nose); at least 8
  int rows = 96;     ///< grid samples in h (default 96: 2.4 mm apart); at least 8
  double noise_m = 0.0;       ///< Gaussian noise along the normal, metres (default 0: the clean face)
  double color_noise = 0.0;   ///< Gaussian noise on each linear RGB channel (default 0)
};

/// A seeded, portable pseudo-random stream (splitmix64 + Box–Muller): the same numbers natively and in
/// wasm, so generated data never depends on the platform's <random> distributions.
class Rng {
 public:
  explicit Rng(std::uint64_t seed) : state_(seed) {}
  std::uint64_t next_u64();
  double uniform();   ///< in [0, 1)
  double gaussian();  ///< N(0, 1)

 private:
  std::uint64_t state_;
  bool has_spare_ = false;
  double spare_ = 0.0;
};

/// The face for given identity coefficients (each ~N(0, 1); shorter vectors are zero-padded). The mesh
/// has rows·columns vertices, 2·(rows−1)·(columns−1) counter-clockwise triangles and colours. `rng` adds
/// the options' noise; pass nullptr for none.
mesh::Mesh simple_face(const VectorXd& shape, const VectorXd& color, const SimpleFaceOptions& options = {},
                       Rng* rng = nullptr);

/// The procedural skin colour of simple_face (linear RGB, each channel in [0, 1]) at arc position
/// u = φ·0.09 m and height v (metres) of its frame, for colour coefficients `color` and the shape
/// coefficients `shape` that place the lips, eyes and brows (each ~N(0, 1), zero-padded). Also used to
/// colour faces of other sources once their features are mapped into this (u, v) frame.
Vector3d simple_face_color(double u, double v, const VectorXd& color, const VectorXd& shape);

/// A face with coefficients drawn from N(0, 1) by Rng(seed), noise included per the options.
mesh::Mesh random_simple_face(std::uint64_t seed, const SimpleFaceOptions& options = {});

/// The demonstration hole of the page: marks missing the vertices of one eye and cheek region and of the
/// forehead above an artificial boundary (about a quarter of the face), returning the n-vector mask.
MaskX demo_hole_mask(const mesh::Mesh& face);

struct SimpleFaceModelOptions {
  int examples = 24;      ///< training faces (default 24, so 23 components)
  int heldout = 8;        ///< faces for the held-out σ² estimate of eq. 9 (default 8)
  std::uint64_t seed = 1; ///< seed of the first face; face i uses seed + i
  SimpleFaceOptions face{96, 96, 0.0003, 0.01};  ///< 0.3 mm scanner-like noise, 1 % colour noise
};

/// A model of simple faces in true correspondence (one grid topology, no registration): plain PCA of
/// `examples` generated faces, σ²_shape and σ²_texture estimated on `heldout` further faces by eq. 9. Unit
/// "m". Tests and benchmarks use it where a model must not depend on the learning loop (the page's default
/// model is `rmorph default-model`'s, learnt from raw scans). Reports phase "simple-face-model" to
/// `progress`; returns kCancelled when `cancel` is set between faces.
StatusOr<model::MorphableModel> make_simple_face_model(const SimpleFaceModelOptions& options = {},
                                                       ProgressSink* progress = nullptr,
                                                       const CancelToken* cancel = nullptr);

}  // namespace rmorph::synth
