// The 3D morphable model of eq. 10:  M(α, β) = (K, s̄ + C_s α, t̄ + C_t β), one LinearModel for shape
// and one for texture on the same triangles K, with the training metadata the model file stores.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "rmorph/mesh/mesh.hpp"
#include "rmorph/model/linear_model.hpp"

namespace rmorph::model {

struct MorphableModel {
  LinearModel shape;    ///< d = 3n positions, unit `unit`
  LinearModel texture;  ///< d = 3n linear RGB in [0, 1]; 0 components (and an empty mean) when untextured
  Matrix3Xi triangles;  ///< 3×f, the reference topology K
  std::string unit = "m";  ///< length unit of `shape` ("m", "cm", "mm"); σ²_shape is in unit²
  int num_examples = 0;     ///< m, examples the model was learnt from
  std::string generator;    ///< what made it ("rmorph default-model", ...), for `rmorph info`

  [[nodiscard]] Eigen::Index num_vertices() const { return shape.dim() / 3; }
  [[nodiscard]] bool has_texture() const { return texture.dim() != 0; }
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

/// The mean face (α = β = 0).
mesh::Mesh mean_mesh(const MorphableModel& model);

/// Regularized reconstruction of an example in model topology (eq. 6 when every vertex is observed,
/// eq. 8 otherwise, using the mask `example.valid`), at σ²_shape and σ²_texture (each ≥ 0). Colour is
/// reconstructed when the model and the example both have it; otherwise the mean texture is used.
/// The result has every vertex valid. Errors: kInvalidArgument for a wrong vertex count, no observed
/// vertex, or a negative σ².
StatusOr<mesh::Mesh> reconstruct(const MorphableModel& model, const mesh::Mesh& example, double sigma2_shape,
                                 double sigma2_texture);

/// Reconstructions of one example at many σ² (the page's slider): factorises eq. 8 once per attribute,
/// after which each σ² costs O(k²) for the coefficients plus O(nk) for s̄ + Cα. Holds a pointer to the
/// model, which must outlive it.
class Reconstructor {
 public:
  /// `example`: n vertices in model topology; `valid` marks the observed ones (empty = all). Errors as for
  /// `reconstruct`, plus NaN/Inf at an observed vertex.
  static StatusOr<Reconstructor> create(const MorphableModel& model, const mesh::Mesh& example);

  /// The reconstruction at σ²_shape, σ²_texture (each ≥ 0), every vertex valid (mean texture when the
  /// example has no colour).
  [[nodiscard]] mesh::Mesh at(double sigma2_shape, double sigma2_texture) const;
  /// Shape coefficients α̂(σ²) of eq. 8.
  [[nodiscard]] VectorXd shape_coefficients(double sigma2) const { return shape_.coefficients(sigma2); }
  /// RMS distance between the example and its reconstruction over the observed vertices, model unit.
  [[nodiscard]] double observed_rms(double sigma2_shape) const;

 private:
  const MorphableModel* model_ = nullptr;
  PartialInference shape_;
  std::optional<PartialInference> texture_;
};

/// The d = 3n coordinate mask of a per-vertex mask (each vertex flag repeated for x, y, z); all ones when
/// `valid` is empty.
MaskX coordinate_mask(const MaskX& valid, Eigen::Index num_vertices);

/// Flattens a 3×n matrix into the d = 3n vector of the paper (x y z interleaved) and back.
VectorXf flatten(const Matrix3Xf& m);
Matrix3Xf unflatten(const VectorXf& v);

}  // namespace rmorph::model
