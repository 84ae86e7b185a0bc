// The 3D morphable model of eq. 10:  M(α, β) = (K, s̄ + C_s α, t̄ + C_t β), one LinearModel for shape
// and one for texture on the same triangles K, with the training metadata the model file stores.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "rmorph/mesh/mesh.hpp"
#include "rmorph/model/linear_model.hpp"
#include "rmorph/model/ppca.hpp"
#include "rmorph/model/synthesizer.hpp"

namespace rmorph::model {

/// The training examples a learnt model carries for review (the paper's supervisor looks at each one's
/// caricature and anti-face): their names (scan file names, as `rmorph train --accept` lists them) and
/// coefficients in this model, α (k_s each) and β (k_t each; empty vectors without texture).
struct TrainingExamples {
  std::vector<std::string> names;
  std::vector<VectorXd> alpha;
  std::vector<VectorXd> beta;
  [[nodiscard]] bool empty() const { return names.empty(); }
};

/// A named point on the model's mean face (statismo's `metadata/landmarks`), model unit and frame.
struct Landmark {
  std::string name;
  Vector3d point;
};

struct MorphableModel {
  LinearModel shape;    ///< d = 3n positions, unit `unit`
  LinearModel texture;  ///< d = 3n linear RGB in [0, 1]; 0 components (and an empty mean) when untextured
  /// Expression deformations (Basel Face Model 2017/2019's `expression` group): d = 3n, unit `unit`,
  /// coefficients γ ~ N(0, I) added to the shape, x = s̄ + C_s α + C_e γ; 0 components and an empty mean
  /// when the model has none. Its mean ē (the mean expression) is already part of `shape.mean`, which is
  /// the mean face every user of the model sees; `expression.mean` keeps ē apart so that an export writes
  /// the statismo groups as they came (neutral shape mean = shape.mean − expression.mean). `sigma2` is
  /// the expression group's noise variance, kept for the export; fits regularise with the shape's σ².
  LinearModel expression;
  std::vector<Landmark> landmarks;  ///< named points on the mean face (may be empty)
  Matrix3Xi triangles;  ///< 3×f, the reference topology K
  std::string unit = "m";  ///< length unit of `shape` ("m", "cm", "mm"); σ²_shape is in unit²
  int num_examples = 0;     ///< m, examples the model was learnt from
  std::string generator;    ///< what made it ("rmorph default-model", ...), for `rmorph info`
  TrainingExamples training;  ///< empty unless the model was learnt by rmorph train

  [[nodiscard]] Eigen::Index num_vertices() const { return shape.dim() / 3; }
  [[nodiscard]] bool has_texture() const { return texture.dim() != 0; }
  [[nodiscard]] bool has_expression() const { return expression.dim() != 0; }
  /// Checks that shape and texture agree with each other and with the triangles.
  [[nodiscard]] Status check() const;
};

struct BuildOptions {
  PcaOptions pca;  ///< shared by shape and texture
};

/// Builds a morphable model from m ≥ 2 examples already in correspondence (same vertex count, complete:
/// no missing vertex; learning from examples with missing vertices is the EM model's job). The triangles
/// are the first example's. Texture is modelled when every example has colours. σ² starts at 0.
/// Errors name the example: "example 3 has 5120 vertices, expected 4096".
StatusOr<MorphableModel> build_model(const std::vector<mesh::Mesh>& examples, const BuildOptions& options = {});

/// The mesh of eq. 10 for coefficients α (shape) and β (texture); shorter vectors are zero-padded.
mesh::Mesh instance(const MorphableModel& model, const VectorXd& alpha, const VectorXd& beta);

/// The same with expression coefficients γ (k_e at most; shorter is zero-padded; ignored without an
/// expression model): positions s̄ + C_s α + C_e γ.
mesh::Mesh instance(const MorphableModel& model, const VectorXd& alpha, const VectorXd& beta, const VectorXd& gamma);

/// The mean face (α = β = 0; with an expression model, the mean expression, which shape.mean includes).
mesh::Mesh mean_mesh(const MorphableModel& model);

/// Regularized reconstruction of an example in model topology (eq. 6 when every vertex is observed,
/// eq. 8 otherwise, using the mask `example.valid`), at σ²_shape and σ²_texture (each ≥ 0). Colour is
/// reconstructed when the model and the example both have it; otherwise the mean texture is used.
/// The result has every vertex valid. Errors: kInvalidArgument for a wrong vertex count, no observed
/// vertex, or a negative σ².
StatusOr<mesh::Mesh> reconstruct(const MorphableModel& model, const mesh::Mesh& example, double sigma2_shape,
                                 double sigma2_texture);

/// What a Reconstructor needs of a model apart from the example, made once per model and shared by the
/// reconstructions of many examples (the page: every scan, fit and brush stroke), so that none of them
/// repeats it: the shape Synthesizer (optional), the joint basis [C_s | C_e] when the model has an
/// expression part (a d × (k_s + k_e) copy), and the BasisGram probes of the shape (or joint) and texture
/// bases (two O(d·k) probes each).
struct InferenceBasis {
  std::shared_ptr<const Synthesizer> shape_synth;  ///< null: positions through model::instance
  std::shared_ptr<const LinearModel> combined;     ///< [C_s | C_e], the shape mean; null without expression
  BasisGram shape;                                 ///< of `combined` when set, else of model.shape
  BasisGram texture;                               ///< of model.texture (k = 0 without colour)
  /// `synthesizer`: also make the shape Synthesizer (of model.shape alone; Reconstructor::at adds the
  /// expression part itself).
  static std::shared_ptr<const InferenceBasis> make(const MorphableModel& model, bool synthesizer);
};

/// Reconstructions of one example at many σ² (the page's slider): factorises eq. 8 once per attribute,
/// after which each σ² costs O(k²) for the coefficients plus O(nk) for s̄ + Cα. Holds a pointer to the
/// model, which must outlive it.
class Reconstructor {
 public:
  /// `example`: n vertices in model topology; `valid` marks the observed ones (empty = all). Errors as for
  /// `reconstruct`, plus NaN/Inf at an observed vertex. `shape`: optional, a Synthesizer of model.shape
  /// (made once per model and shared by the reconstructions of many examples); at() then synthesizes
  /// positions through it (at 50,000 vertices × 199 components 1.7–2.6× faster natively, 1.3–1.6× in
  /// wasm: tools/bench/bench_slider.cpp).
  static StatusOr<Reconstructor> create(const MorphableModel& model, const mesh::Mesh& example,
                                        std::shared_ptr<const Synthesizer> shape = nullptr);
  /// The same with what InferenceBasis::make(model, …) prepared (the same result, bit for bit, as
  /// without it; errors also when `basis` was made for another model's sizes).
  static StatusOr<Reconstructor> create(const MorphableModel& model, const mesh::Mesh& example,
                                        const std::shared_ptr<const InferenceBasis>& basis);

  /// The reconstruction at σ²_shape, σ²_texture (each ≥ 0), every vertex valid (mean texture when the
  /// example has no colour).
  [[nodiscard]] mesh::Mesh at(double sigma2_shape, double sigma2_texture) const;
  /// Shape coefficients α̂(σ²) of eq. 8. With an expression part, eq. 8 is solved over [C_s | C_e] (both
  /// priors N(0, I), the shape's σ²) and α̂ is the first k_s of the solution.
  [[nodiscard]] VectorXd shape_coefficients(double sigma2) const;
  /// Expression coefficients γ̂(σ²) of that joint solution (empty without an expression part).
  [[nodiscard]] VectorXd expression_coefficients(double sigma2) const;
  /// RMS distance between the example and its reconstruction over the observed vertices, model unit.
  [[nodiscard]] double observed_rms(double sigma2_shape) const;
  /// Texture coefficients β̂(σ²) (empty when the example or the model has no colour).
  [[nodiscard]] VectorXd texture_coefficients(double sigma2) const {
    return texture_ ? texture_->coefficients(sigma2) : VectorXd();
  }
  /// How unsure the completion is: per vertex, the posterior variance of the reconstructed position,
  /// tr(C_v Σ_α C_vᵀ) over its 3 coordinates (unit²; n values; 0 at σ² = 0). O(n·k²).
  [[nodiscard]] VectorXd vertex_variance(double sigma2_shape) const;
  /// The shape Synthesizer given to create() (null if none).
  [[nodiscard]] const std::shared_ptr<const Synthesizer>& shape_synthesizer() const { return shape_synth_; }

 private:
  static StatusOr<Reconstructor> create_with(const MorphableModel& model, const mesh::Mesh& example,
                                             const std::shared_ptr<const InferenceBasis>& basis, bool grams);
  const MorphableModel* model_ = nullptr;
  std::shared_ptr<const Synthesizer> shape_synth_;  // not used with an expression part
  std::shared_ptr<const LinearModel> combined_;      // [C_s | C_e] with the shape mean, when expression
  PartialInference shape_;
  std::optional<PartialInference> texture_;
};

/// Caricature (factor 2) and anti-face (factor −1) of the paper's sec. 4: instance(factor·α, factor·β).
/// At factor 1 it is the instance of α, β itself.
mesh::Mesh caricature(const MorphableModel& model, const VectorXd& alpha, const VectorXd& beta, double factor);

/// Morph between two faces given by their coefficients: eq. 1 with a = b = (1 − t, t) written through
/// eq. 10, i.e. instance((1 − t)α₀ + tα₁, (1 − t)β₀ + tβ₁). t in [0, 1] interpolates; other t extrapolate.
mesh::Mesh morph(const MorphableModel& model, const VectorXd& alpha0, const VectorXd& beta0, const VectorXd& alpha1,
                 const VectorXd& beta1, double t);

/// Polymorph (eq. 1 through eq. 10): with Sᵢ = s̄ + C_s αᵢ, Σ aᵢSᵢ = (Σaᵢ) s̄ + C_s Σ aᵢαᵢ, and likewise for
/// texture with b. `alphas` is k_s×p (one column per example), `betas` k_t×p (or 0×0 without texture),
/// `a`, `b` p weights in [0, 1] (eq. 1's constraint). Errors (kInvalidArgument): sizes, weights outside
/// [0, 1].
StatusOr<mesh::Mesh> polymorph(const MorphableModel& model, const MatrixXd& alphas, const MatrixXd& betas,
                               const VectorXd& a, const VectorXd& b);

/// A random face of the model: α, β ~ N(0, I) drawn from a seeded portable stream (splitmix64 and
/// Box–Muller, the same numbers natively and in wasm), eq. 10 without noise.
mesh::Mesh sample(const MorphableModel& model, std::uint64_t seed);
/// The n(3)×m examples' shape coordinates (`texture` false) or colours (`texture` true) with their
/// `valid` masks, for PPCA. Errors (kInvalidArgument) name the example by index: "example 3 has 5120
/// vertices, expected 4096", "example 2 has no colours".
StatusOr<ExampleData> example_data(const std::vector<mesh::Mesh>& examples, bool texture);

/// The d = 3n coordinate mask of a per-vertex mask (each vertex flag repeated for x, y, z); all ones when
/// `valid` is empty.
MaskX coordinate_mask(const MaskX& valid, Eigen::Index num_vertices);

/// Flattens a 3×n matrix into the d = 3n vector of the paper (x y z interleaved) and back.
VectorXf flatten(const Matrix3Xf& m);
Matrix3Xf unflatten(const VectorXf& v);

}  // namespace rmorph::model
