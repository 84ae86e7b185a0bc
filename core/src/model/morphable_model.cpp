// The morphable model of eq. 10, M(α, β) = (K, s̄ + C_s α, t̄ + C_t β): building it from complete examples
// in correspondence (plain PCA per attribute), instances, and regularized reconstruction of a partial
// example (eq. 6 complete, eq. 8 with missing vertices).
#include "rmorph/model/morphable_model.hpp"

#include <algorithm>
#include <cmath>
#include <string>

namespace rmorph::model {

VectorXf flatten(const Matrix3Xf& m) { return Eigen::Map<const VectorXf>(m.data(), m.size()); }

Matrix3Xf unflatten(const VectorXf& v) {
  assert(v.size() % 3 == 0);
  return Eigen::Map<const Matrix3Xf>(v.data(), 3, v.size() / 3);
}

MaskX coordinate_mask(const MaskX& valid, Eigen::Index num_vertices) {
  MaskX out(3 * num_vertices);
  for (Eigen::Index i = 0; i < num_vertices; ++i) {
    const std::uint8_t f = valid.size() == 0 ? 1 : (valid[i] != 0 ? 1 : 0);
    out.segment<3>(3 * i).setConstant(f);
  }
  return out;
}

Status MorphableModel::check() const {
  RMORPH_RETURN_IF_ERROR(shape.check().with_context("shape model"));
  if (shape.dim() == 0 || shape.dim() % 3 != 0) {
    return invalid_argument("shape model dimension " + std::to_string(shape.dim()) + " is not 3 × vertices");
  }
  // Texture and expression: absent (no mean, no components) or on the shape's vertices.
  const auto optional_part = [this](const LinearModel& part, const std::string& name) -> Status {
    if (part.dim() == 0) {
      return part.components() == 0 ? ok_status() : invalid_argument(name + " model has components but no mean");
    }
    RMORPH_RETURN_IF_ERROR(part.check().with_context(name + " model"));
    if (part.dim() != shape.dim()) {
      return invalid_argument(name + " model has " + std::to_string(part.dim() / 3) + " vertices, shape " +
                              std::to_string(shape.dim() / 3));
    }
    return ok_status();
  };
  RMORPH_RETURN_IF_ERROR(optional_part(texture, "texture"));
  RMORPH_RETURN_IF_ERROR(optional_part(expression, "expression"));
  for (std::size_t i = 0; i < landmarks.size(); ++i) {
    if (landmarks[i].name.empty() || !landmarks[i].point.allFinite()) {
      return invalid_argument("landmark " + std::to_string(i) + " has an empty name or a non-finite point");
    }
  }
  const std::size_t t = training.names.size();
  if (training.alpha.size() != t || (!training.beta.empty() && training.beta.size() != t)) {
    return invalid_argument("training examples: " + std::to_string(t) + " names but " +
                            std::to_string(training.alpha.size()) + " α and " + std::to_string(training.beta.size()) +
                            " β vectors");
  }
  for (std::size_t i = 0; i < t; ++i) {
    const std::string which = "training example " + std::to_string(i) + " (" + training.names[i] + ")";
    if (training.alpha[i].size() != shape.components() || !training.alpha[i].allFinite()) {
      return invalid_argument(which + ": α has " + std::to_string(training.alpha[i].size()) +
                              " values (finite ones expected), the shape model " +
                              std::to_string(shape.components()) + " components");
    }
    if (!training.beta.empty() && (training.beta[i].size() != texture.components() || !training.beta[i].allFinite())) {
      return invalid_argument(which + ": β has " + std::to_string(training.beta[i].size()) +
                              " values (finite ones expected), the texture model " +
                              std::to_string(texture.components()) + " components");
    }
  }
  mesh::Mesh m;
  m.positions = unflatten(shape.mean);
  m.triangles = triangles;
  return mesh::validate(m).with_context("mean shape");
}

StatusOr<MorphableModel> build_model(const std::vector<mesh::Mesh>& examples, const BuildOptions& options) {
  const auto m = static_cast<Eigen::Index>(examples.size());
  if (m < 2) return invalid_argument("a model needs at least 2 examples, got " + std::to_string(m));
  const Eigen::Index n = examples.front().num_vertices();
  bool textured = true;
  for (Eigen::Index j = 0; j < m; ++j) {
    const mesh::Mesh& e = examples[static_cast<std::size_t>(j)];
    const std::string which = "example " + std::to_string(j);
    if (e.num_vertices() != n) {
      return invalid_argument(which + " has " + std::to_string(e.num_vertices()) + " vertices, expected " +
                              std::to_string(n));
    }
    if (e.num_valid() != n) {
      return invalid_argument(which + " has " + std::to_string(n - e.num_valid()) +
                              " missing vertices; building from incomplete examples needs the EM model");
    }
    RMORPH_RETURN_IF_ERROR(mesh::validate(e).with_context(which));
    textured = textured && e.has_colors();
  }
  MatrixXf shapes(3 * n, m);
  MatrixXf textures(textured ? 3 * n : 0, textured ? m : 0);
  for (Eigen::Index j = 0; j < m; ++j) {
    shapes.col(j) = flatten(examples[static_cast<std::size_t>(j)].positions);
    if (textured) textures.col(j) = flatten(examples[static_cast<std::size_t>(j)].colors);
  }
  MorphableModel model;
  RMORPH_ASSIGN_OR_RETURN(model.shape, build_pca(shapes, options.pca));
  if (textured) {
    RMORPH_ASSIGN_OR_RETURN(model.texture, build_pca(textures, options.pca));
  }
  model.triangles = examples.front().triangles;
  model.num_examples = static_cast<int>(m);
  return model;
}

mesh::Mesh instance(const MorphableModel& model, const VectorXd& alpha, const VectorXd& beta) {
  mesh::Mesh out;
  const Eigen::Index n = model.num_vertices();
  out.positions.resize(3, n);
  synthesize_to(model.shape, alpha, Eigen::Map<VectorXf>(out.positions.data(), 3 * n));
  if (model.has_texture()) {
    out.colors.resize(3, n);
    synthesize_to(model.texture, beta, Eigen::Map<VectorXf>(out.colors.data(), 3 * n));
  }
  out.triangles = model.triangles;
  return out;
}

mesh::Mesh instance(const MorphableModel& model, const VectorXd& alpha, const VectorXd& beta, const VectorXd& gamma) {
  mesh::Mesh out = instance(model, alpha, beta);
  const Eigen::Index k = std::min<Eigen::Index>(gamma.size(), model.expression.components());
  if (model.has_expression() && k > 0) {
    Eigen::Map<VectorXf> x(out.positions.data(), out.positions.size());
    x.noalias() += model.expression.basis.leftCols(k) * gamma.head(k).cast<float>();
  }
  return out;
}

mesh::Mesh mean_mesh(const MorphableModel& model) { return instance(model, VectorXd(), VectorXd()); }

namespace {
/// Whether eq. 8 is solved over the joint [C_s | C_e] (a model with expression components).
bool joint(const MorphableModel& model) { return model.has_expression() && model.expression.components() > 0; }

std::shared_ptr<const LinearModel> combined_basis(const MorphableModel& model) {
  if (!joint(model)) return nullptr;
  // Shape and expression together: eq. 8 over [C_s | C_e] (both priors N(0, I)), σ² the shape's.
  auto combined = std::make_shared<LinearModel>();
  combined->mean = model.shape.mean;
  combined->basis.resize(model.shape.dim(), model.shape.components() + model.expression.components());
  combined->basis << model.shape.basis, model.expression.basis;
  return combined;
}
}  // namespace

std::shared_ptr<const InferenceBasis> InferenceBasis::make(const MorphableModel& model, bool synthesizer) {
  auto b = std::make_shared<InferenceBasis>();
  b->combined = combined_basis(model);
  b->shape = BasisGram::of(b->combined ? *b->combined : model.shape);
  if (model.has_texture()) b->texture = BasisGram::of(model.texture);
  if (synthesizer) b->shape_synth = std::make_shared<const Synthesizer>(model.shape);
  return b;
}

StatusOr<Reconstructor> Reconstructor::create(const MorphableModel& model, const mesh::Mesh& example,
                                              std::shared_ptr<const Synthesizer> shape) {
  auto basis = std::make_shared<InferenceBasis>();
  basis->shape_synth = std::move(shape);
  basis->combined = combined_basis(model);
  return create_with(model, example, basis, false);
}

StatusOr<Reconstructor> Reconstructor::create(const MorphableModel& model, const mesh::Mesh& example,
                                              const std::shared_ptr<const InferenceBasis>& basis) {
  if (!basis) return invalid_argument("the inference basis is null");
  const Eigen::Index ks = model.shape.components() + (joint(model) ? model.expression.components() : 0);
  if (basis->shape.norms2.size() != ks || basis->shape.dim != model.shape.dim() ||
      (model.has_texture() && (basis->texture.norms2.size() != model.texture.components() ||
                               basis->texture.dim != model.texture.dim())) ||
      (basis->combined != nullptr) != joint(model)) {
    return invalid_argument("the inference basis was made for another model");
  }
  return create_with(model, example, basis, true);
}

StatusOr<Reconstructor> Reconstructor::create_with(const MorphableModel& model, const mesh::Mesh& example,
                                                   const std::shared_ptr<const InferenceBasis>& basis, bool grams) {
  const Eigen::Index n = model.num_vertices();
  if (example.num_vertices() != n) {
    return invalid_argument("the example has " + std::to_string(example.num_vertices()) +
                            " vertices but the model has " + std::to_string(n));
  }
  if (example.has_mask() && example.valid.size() != n) return invalid_argument("the example's mask has the wrong size");
  if (example.num_valid() == 0) return invalid_argument("the example has no observed vertex");
  const auto& shape = basis->shape_synth;
  if (shape && (shape->dim() != model.shape.dim() || shape->components() != model.shape.components())) {
    return invalid_argument("the shape synthesizer was made for another model");
  }
  const MaskX mask = coordinate_mask(example.valid, n);
  Reconstructor r;
  r.model_ = &model;
  r.shape_synth_ = shape;
  r.combined_ = basis->combined;
  RMORPH_ASSIGN_OR_RETURN(r.shape_, PartialInference::create(r.combined_ ? *r.combined_ : model.shape, mask,
                                                             flatten(example.positions), grams ? &basis->shape : nullptr));
  if (model.has_texture() && example.has_colors() && example.colors.cols() == n) {
    RMORPH_ASSIGN_OR_RETURN(r.texture_, PartialInference::create(model.texture, mask, flatten(example.colors),
                                                                 grams ? &basis->texture : nullptr));
  }
  return r;
}

mesh::Mesh Reconstructor::at(double sigma2_shape, double sigma2_texture) const {
  assert(sigma2_shape >= 0.0 && sigma2_texture >= 0.0);
  // With every coordinate observed, PartialInference is exactly eq. 6 (tested), so one path serves both.
  const VectorXd beta = texture_ ? texture_->coefficients(sigma2_texture) : VectorXd();
  if (combined_) return instance(*model_, shape_coefficients(sigma2_shape), beta, expression_coefficients(sigma2_shape));
  if (!shape_synth_) return instance(*model_, shape_.coefficients(sigma2_shape), beta);
  mesh::Mesh out = instance(*model_, VectorXd(), beta);  // mean positions, overwritten below
  shape_synth_->synthesize_to(shape_.coefficients(sigma2_shape), Eigen::Map<VectorXf>(out.positions.data(), out.positions.size()));
  return out;
}

VectorXd Reconstructor::shape_coefficients(double sigma2) const {
  const VectorXd c = shape_.coefficients(sigma2);
  return combined_ ? VectorXd(c.head(model_->shape.components())) : c;
}

VectorXd Reconstructor::expression_coefficients(double sigma2) const {
  if (!combined_) return VectorXd();
  const VectorXd c = shape_.coefficients(sigma2);
  return c.tail(model_->expression.components());
}

double Reconstructor::observed_rms(double sigma2_shape) const {
  const double vertices = static_cast<double>(shape_.observed_count()) / 3.0;
  return std::sqrt(shape_.observed_residual2(sigma2_shape) / vertices);
}

VectorXd Reconstructor::vertex_variance(double sigma2_shape) const {
  const VectorXd per_coordinate = shape_.predictive_variance(combined_ ? *combined_ : model_->shape, sigma2_shape);
  return Eigen::Map<const Eigen::Matrix3Xd>(per_coordinate.data(), 3, per_coordinate.size() / 3).colwise().sum().transpose();
}

mesh::Mesh caricature(const MorphableModel& model, const VectorXd& alpha, const VectorXd& beta, double factor) {
  return instance(model, factor * alpha, factor * beta);  // sec. 4: α·2 caricature, α·(−1) anti-face
}

mesh::Mesh morph(const MorphableModel& model, const VectorXd& alpha0, const VectorXd& beta0, const VectorXd& alpha1,
                 const VectorXd& beta1, double t) {
  auto mix = [t](const VectorXd& x0, const VectorXd& x1) {
    VectorXd out = VectorXd::Zero(std::max(x0.size(), x1.size()));
    out.head(x0.size()) += (1.0 - t) * x0;
    out.head(x1.size()) += t * x1;
    return out;
  };
  return instance(model, mix(alpha0, alpha1), mix(beta0, beta1));
}

StatusOr<mesh::Mesh> polymorph(const MorphableModel& model, const MatrixXd& alphas, const MatrixXd& betas,
                               const VectorXd& a, const VectorXd& b) {
  const Eigen::Index p = alphas.cols();
  if (alphas.rows() > model.shape.components()) return invalid_argument("polymorph: more shape coefficients than components");
  if (a.size() != p) return invalid_argument("polymorph: " + std::to_string(p) + " examples but " + std::to_string(a.size()) + " shape weights");
  if (model.has_texture() && betas.size() != 0) {
    if (betas.cols() != p || b.size() != p || betas.rows() > model.texture.components()) {
      return invalid_argument("polymorph: texture coefficients and weights must match the examples");
    }
  }
  for (Eigen::Index i = 0; i < a.size(); ++i)
    if (!(a[i] >= 0.0 && a[i] <= 1.0)) return invalid_argument("polymorph: shape weight " + std::to_string(i) + " is outside [0, 1]");
  for (Eigen::Index i = 0; i < b.size(); ++i)
    if (!(b[i] >= 0.0 && b[i] <= 1.0)) return invalid_argument("polymorph: texture weight " + std::to_string(i) + " is outside [0, 1]");
  mesh::Mesh out;
  // eq. 1 = (Σa) s̄ + C Σ aᵢαᵢ
  VectorXf s = static_cast<float>(a.sum()) * model.shape.mean;
  if (p > 0) s.noalias() += model.shape.basis.leftCols(alphas.rows()) * (alphas * a).cast<float>();
  out.positions = unflatten(s);
  if (model.has_texture()) {
    const double bsum = betas.size() != 0 ? b.sum() : a.sum();
    VectorXf t = static_cast<float>(bsum) * model.texture.mean;
    if (betas.size() != 0 && p > 0) t.noalias() += model.texture.basis.leftCols(betas.rows()) * (betas * b).cast<float>();
    out.colors = unflatten(t);
  }
  out.triangles = model.triangles;
  return out;
}

namespace {
/// splitmix64 + Box–Muller: portable N(0, 1) numbers.
class Normal {
 public:
  explicit Normal(std::uint64_t seed) : state_(seed) {}
  double operator()() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    double u1 = 0.0;
    do { u1 = uniform(); } while (u1 <= 0.0);
    const double u2 = uniform();
    const double r = std::sqrt(-2.0 * std::log(u1));
    spare_ = r * std::sin(2.0 * 3.14159265358979323846 * u2);
    has_spare_ = true;
    return r * std::cos(2.0 * 3.14159265358979323846 * u2);
  }

 private:
  double uniform() {
    std::uint64_t z = (state_ += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    z ^= z >> 31;
    return static_cast<double>(z >> 11) * 0x1.0p-53;
  }
  std::uint64_t state_;
  bool has_spare_ = false;
  double spare_ = 0.0;
};
}  // namespace

mesh::Mesh sample(const MorphableModel& model, std::uint64_t seed) {
  Normal normal(seed);
  VectorXd alpha(model.shape.components());
  for (Eigen::Index i = 0; i < alpha.size(); ++i) alpha[i] = normal();
  VectorXd beta(model.texture.components());
  for (Eigen::Index i = 0; i < beta.size(); ++i) beta[i] = normal();
  return instance(model, alpha, beta);
}

StatusOr<ExampleData> example_data(const std::vector<mesh::Mesh>& examples, bool texture) {
  if (examples.empty()) return invalid_argument("no examples");
  const Eigen::Index n = examples.front().num_vertices();
  const auto m = static_cast<Eigen::Index>(examples.size());
  ExampleData data;
  data.values.resize(3 * n, m);
  bool any_missing = false;
  for (Eigen::Index j = 0; j < m; ++j) {
    const mesh::Mesh& e = examples[static_cast<std::size_t>(j)];
    if (e.num_vertices() != n) {
      return invalid_argument("example " + std::to_string(j) + " has " + std::to_string(e.num_vertices()) +
                              " vertices, expected " + std::to_string(n));
    }
    if (e.has_mask() && e.valid.size() != n) return invalid_argument("example " + std::to_string(j) + ": the valid mask has the wrong size");
    if (texture && e.colors.cols() != n) return invalid_argument("example " + std::to_string(j) + " has no colours");
    any_missing = any_missing || e.num_valid() != n;
  }
  if (any_missing) data.observed = VertexMask::Ones(n, m);
  for (Eigen::Index j = 0; j < m; ++j) {
    const mesh::Mesh& e = examples[static_cast<std::size_t>(j)];
    data.values.col(j) = flatten(texture ? e.colors : e.positions);
    for (Eigen::Index v = 0; v < n; ++v) {
      if (!e.is_valid(v)) {
        data.observed(v, j) = 0;
        data.values.col(j).segment<3>(3 * v).setZero();
      }
    }
  }
  RMORPH_RETURN_IF_ERROR(data.check());
  return data;
}

StatusOr<mesh::Mesh> reconstruct(const MorphableModel& model, const mesh::Mesh& example, double sigma2_shape,
                                 double sigma2_texture) {
  if (!(sigma2_shape >= 0.0) || !(sigma2_texture >= 0.0)) return invalid_argument("sigma2 must be >= 0");
  RMORPH_ASSIGN_OR_RETURN(const Reconstructor r, Reconstructor::create(model, example));
  return r.at(sigma2_shape, sigma2_texture);
}

}  // namespace rmorph::model
