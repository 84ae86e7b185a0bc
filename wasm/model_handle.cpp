#include "model_handle.hpp"

#include <cmath>
#include <limits>

#include "conversions.hpp"
#include "rmorph/fit/completion.hpp"
#include "rmorph/io/model_file.hpp"
#include "rmorph/io/obj.hpp"
#include "rmorph/io/ply.hpp"
#include "rmorph/io/statismo.hpp"
#include "rmorph/model/linear_model.hpp"

namespace rmorph::wasm {

using emscripten::val;

val ModelHandle::load(const val& bytes, const std::string& name) {
  auto model = io::model_from_glb(bytes_from_js(bytes), name);
  if (!model.ok()) return error_to_js(model.status());
  install(std::move(model).value());
  return val::undefined();
}

val ModelHandle::load_statismo(const val& content, const std::string& name) {
  auto c = statismo_from_js(content);
  if (!c.ok()) return error_to_js(c.status().with_context(name));
  io::StatismoOptions options;
  if (content["unit"].isString()) options.unit = content["unit"].as<std::string>();
  auto model = io::model_from_statismo(*c, options);
  if (!model.ok()) return error_to_js(model.status().with_context(name));
  install(std::move(model).value());
  return val::undefined();
}

void ModelHandle::install(model::MorphableModel&& model) {
  example_.reset();  // it points into the model it replaces
  fit_abort();
  prepared_.reset();  // so does the fit's preparation
  basis_.reset();
  slider_mesh_ = mesh::Mesh();
  model_ = std::make_unique<model::MorphableModel>(std::move(model));
}

val ModelHandle::info() const {
  if (!model_) return error_to_js(invalid_argument("no model is loaded"));
  const model::MorphableModel& m = *model_;
  val out = val::object();
  out.set("vertices", static_cast<double>(m.num_vertices()));
  out.set("triangles", static_cast<double>(m.triangles.cols()));
  out.set("shapeComponents", static_cast<double>(m.shape.components()));
  out.set("textureComponents", static_cast<double>(m.texture.components()));
  out.set("expressionComponents", static_cast<double>(m.expression.components()));
  out.set("landmarks", static_cast<double>(m.landmarks.size()));
  out.set("sigma2Shape", m.shape.sigma2);
  out.set("sigma2Texture", m.texture.sigma2);
  out.set("unit", m.unit);
  out.set("examples", m.num_examples);
  out.set("generator", m.generator);
  out.set("shapeStddev", val(emscripten::typed_memory_view(static_cast<std::size_t>(m.shape.w.size()), m.shape.w.data()))
                             .call<val>("slice"));
  return out;
}

const std::shared_ptr<const model::InferenceBasis>& ModelHandle::inference_basis() {
  if (!basis_) basis_ = model::InferenceBasis::make(*model_, true);
  return basis_;
}

namespace {
val not_loaded() { return error_to_js(invalid_argument("no model is loaded")); }
}  // namespace

val ModelHandle::mean() const { return model_ ? mesh_to_js(model::mean_mesh(*model_)) : not_loaded(); }

double ModelHandle::df(double sigma2) const {
  return model_ ? model::degrees_of_freedom(model_->shape, sigma2) : std::numeric_limits<double>::quiet_NaN();
}

val ModelHandle::set_example(const val& mesh) {
  if (!model_) return not_loaded();
  auto example = mesh_from_js(mesh);
  if (!example.ok()) return error_to_js(example.status());
  mesh::ValidateOptions lenient;
  lenient.reject_duplicate_triangles = false;
  if (const Status s = mesh::validate(*example, lenient); !s.ok()) return error_to_js(s.with_context("example"));
  auto r = model::Reconstructor::create(*model_, *example, inference_basis());
  if (!r.ok()) return error_to_js(r.status());
  example_ = std::move(r).value();
  example_mesh_ = std::move(example).value();
  return val::undefined();
}

namespace {
Status check_sigma2(double s2) {
  return s2 >= 0.0 && std::isfinite(s2) ? ok_status() : invalid_argument("sigma2 must be a finite number >= 0");
}
}  // namespace

val ModelHandle::reconstruct(double sigma2_shape, double sigma2_texture) const {
  if (!example_) return error_to_js(invalid_argument("no example is set (call setExample first)"));
  if (Status s = check_sigma2(sigma2_shape); !s.ok()) return error_to_js(s);
  if (Status s = check_sigma2(sigma2_texture); !s.ok()) return error_to_js(s);
  return mesh_to_js(example_->at(sigma2_shape, sigma2_texture));
}

val ModelHandle::reconstruct_arrays(double sigma2_shape, double sigma2_texture, bool with_colors) const {
  if (!example_) return error_to_js(invalid_argument("no example is set (call setExample first)"));
  if (Status s = check_sigma2(sigma2_shape); !s.ok()) return error_to_js(s);
  if (Status s = check_sigma2(sigma2_texture); !s.ok()) return error_to_js(s);
  // Shape only unless asked: the σ² slider moves σ²_shape, so the colours stay as they were (half the
  // work of Reconstructor::at, which synthesizes both).
  val colors = val::null();
  if (with_colors) {
    const mesh::Mesh full = example_->at(sigma2_shape, sigma2_texture);
    if (full.has_colors()) {
      colors = val(emscripten::typed_memory_view(static_cast<std::size_t>(full.colors.size()), full.colors.data()))
                   .call<val>("slice");
    }
  }
  mesh::Mesh& m = slider_mesh_;
  if (m.triangles.cols() != model_->triangles.cols()) m.triangles = model_->triangles;  // once per model
  m.positions.resize(3, model_->num_vertices());
  Eigen::Map<VectorXf> x(m.positions.data(), m.positions.size());
  example_->shape_synthesizer()->synthesize_to(example_->shape_coefficients(sigma2_shape), x);
  if (model_->has_expression() && model_->expression.components() > 0) {
    // The joint eq. 8 solution's expression part (Reconstructor): + C_e γ̂.
    x.noalias() += model_->expression.basis * example_->expression_coefficients(sigma2_shape).cast<float>();
  }
  // Normals here (area-weighted, core/mesh): about 10× cheaper than three.js's computeVertexNormals.
  slider_normals_ = mesh::vertex_normals(m);
  // Views into this handle's buffers, not copies: rmorph.js copies them out before anything else runs in
  // the module (the next allocation may move or reuse them), into arrays the caller may recycle.
  val out = val::object();
  out.set("positions", val(emscripten::typed_memory_view(static_cast<std::size_t>(m.positions.size()), m.positions.data())));
  out.set("normals", val(emscripten::typed_memory_view(static_cast<std::size_t>(slider_normals_.size()), slider_normals_.data())));
  out.set("colors", colors);
  return out;
}

val ModelHandle::observed_rms(double sigma2_shape) const {
  if (!example_) return error_to_js(invalid_argument("no example is set (call setExample first)"));
  if (Status s = check_sigma2(sigma2_shape); !s.ok()) return error_to_js(s);
  return val(example_->observed_rms(sigma2_shape));
}

val ModelHandle::export_glb(const val& mesh) const {
  if (!model_) return not_loaded();
  auto m = mesh_from_js(mesh);
  if (!m.ok()) return error_to_js(m.status());
  auto glb = io::mesh_to_glb(*m, io::meters_per_unit(model_->unit));
  if (!glb.ok()) return error_to_js(glb.status());
  return bytes_to_js(*glb);
}

val ModelHandle::model_glb() const {
  if (!model_) return not_loaded();
  auto glb = io::model_to_glb(*model_);
  if (!glb.ok()) return error_to_js(glb.status());
  return bytes_to_js(*glb);
}

namespace {
val floats_to_js(const VectorXd& v) {
  const VectorXf f = v.cast<float>();
  return val(emscripten::typed_memory_view(static_cast<std::size_t>(f.size()), f.data())).call<val>("slice");
}
val doubles_to_js(const VectorXd& v) {
  return val(emscripten::typed_memory_view(static_cast<std::size_t>(v.size()), v.data())).call<val>("slice");
}
VectorXd doubles_from_js(const val& array) {
  if (array.isUndefined() || array.isNull()) return VectorXd();
  const std::vector<double> d = emscripten::convertJSArrayToNumberVector<double>(array);
  return Eigen::Map<const VectorXd>(d.data(), static_cast<Eigen::Index>(d.size()));
}
bool present(const val& v) { return !v.isUndefined() && !v.isNull(); }
}  // namespace

val ModelHandle::fit_begin(const val& scan, const std::string& name, const val& options, const val& progress) {
  if (!model_) return not_loaded();
  fit_abort();
  auto m = mesh_from_js(scan);
  if (!m.ok()) return error_to_js(m.status().with_context(name));
  fit::FitOptions o;
  if (present(options)) {
    if (present(options["iterations"])) o.iterations = options["iterations"].as<int>();
    if (present(options["seed"])) o.seed = static_cast<std::uint64_t>(options["seed"].as<double>());
    if (present(options["unitsPerMetre"])) o.align.scan_unit.units_per_metre = options["unitsPerMetre"].as<double>();
  }
  if (Status s = fit::validate(o); !s.ok()) return error_to_js(s);
  fit_scan_ = std::make_unique<mesh::Mesh>(std::move(m).value());
  CallbackProgress sink([&progress](std::string_view phase, double fraction, std::string_view message) {
    if (progress.typeOf().as<std::string>() == "function") {
      progress(std::string(phase), fraction, std::string(message));
    }
  });
  // The model's part of the set-up (basis copy, mean normals, alignment reference) once per model.
  if (!prepared_) {
    auto p = fit::PreparedModel::create(*model_);
    if (!p.ok()) {
      fit_scan_.reset();
      return error_to_js(p.status());
    }
    prepared_ = std::move(p).value();
  }
  auto f = fit::Fitter::create(prepared_, *fit_scan_, o, name, &sink, nullptr);
  if (!f.ok()) {
    fit_scan_.reset();
    return error_to_js(f.status());
  }
  fitter_.emplace(std::move(f).value());
  val out = val::object();
  out.set("iterations", o.iterations);
  out.set("alignment", val::null());
  return out;
}

val ModelHandle::fit_step() {
  if (!fitter_) return error_to_js(invalid_argument("no fit is in progress"));
  auto r = fitter_->step();
  if (!r.ok()) return error_to_js(r.status());
  val out = val::object();
  out.set("iteration", fitter_->iteration());
  out.set("done", fitter_->done());
  out.set("components", r->components);
  out.set("samples", r->samples);
  out.set("matched", r->matched);
  out.set("rms", r->rms);
  return out;
}

val ModelHandle::fit_finish() {
  if (!fitter_) return error_to_js(invalid_argument("no fit is in progress"));
  auto r = fitter_->finish();
  const std::unique_ptr<mesh::Mesh> scan = std::move(fit_scan_);
  fitter_.reset();
  if (!r.ok()) return error_to_js(r.status());
  fit::FitResult& fr = *r;
  // The warped scan becomes the example: eq. 8 on its observed (matched) vertices.
  auto rec = model::Reconstructor::create(*model_, fr.warped, inference_basis());
  if (!rec.ok()) return error_to_js(rec.status().with_context("the fitted scan"));
  example_ = std::move(rec).value();
  example_mesh_ = fr.warped;
  const double s = fr.pose.scale;
  VectorXd distance = fr.distance / s;  // scan units → model units
  for (Eigen::Index i = 0; i < distance.size(); ++i) {
    if (!std::isfinite(distance[i])) distance[i] = -1.0;
  }
  const Matrix3Xf in_model = fr.pose.inverse().apply(scan->positions);
  val out = val::object();
  out.set("approximation", mesh_to_js(fr.approximation));
  out.set("warped", mesh_to_js(fr.warped));
  out.set("scan", val(emscripten::typed_memory_view(static_cast<std::size_t>(in_model.size()), in_model.data()))
                      .call<val>("slice"));
  out.set("distance", floats_to_js(distance));
  out.set("matchedFraction", fr.matched_fraction);
  out.set("observedRms", fr.observed_rms / s);
  out.set("poseScale", s);
  // model → scan: x_scan = scale·R·x_model + t (scan units), R row-major; exportMesh takes it back.
  val pose = val::object();
  pose.set("scale", s);
  const Eigen::Matrix<double, 3, 3, Eigen::RowMajor> rot = fr.pose.rotation;
  pose.set("rotation", doubles_to_js(Eigen::Map<const VectorXd>(rot.data(), 9)));
  pose.set("translation", doubles_to_js(fr.pose.translation));
  out.set("pose", pose);
  out.set("alpha", doubles_to_js(fr.alpha));
  out.set("beta", doubles_to_js(fr.beta));
  out.set("gamma", doubles_to_js(fr.gamma));
  // Why the fit may be poor (fit::FitResult::warnings), one sentence each; the page shows them.
  val warnings = val::array();
  for (const std::string& w : fr.warnings) warnings.call<void>("push", val(w));
  out.set("warnings", warnings);
  out.set("scanInsideOut", fr.scan_inside_out);
  if (fr.alignment) out.set("scaleSource", val(fr.alignment->scale_source));
  return out;
}

void ModelHandle::fit_abort() {
  fitter_.reset();
  fit_scan_.reset();
}

val ModelHandle::coefficients(double sigma2_shape, double sigma2_texture) const {
  if (!example_) return error_to_js(invalid_argument("no example is set (call setExample first)"));
  if (Status s = check_sigma2(sigma2_shape); !s.ok()) return error_to_js(s);
  if (Status s = check_sigma2(sigma2_texture); !s.ok()) return error_to_js(s);
  val out = val::object();
  out.set("alpha", doubles_to_js(example_->shape_coefficients(sigma2_shape)));
  out.set("beta", doubles_to_js(example_->texture_coefficients(sigma2_texture)));
  out.set("gamma", doubles_to_js(example_->expression_coefficients(sigma2_shape)));
  return out;
}

val ModelHandle::caricature(const val& alpha, const val& beta, double factor) const {
  if (!model_) return not_loaded();
  if (!std::isfinite(factor)) return error_to_js(invalid_argument("the caricature factor must be finite"));
  const VectorXd a = doubles_from_js(alpha), b = doubles_from_js(beta);
  if (a.size() > model_->shape.components() || b.size() > model_->texture.components()) {
    return error_to_js(invalid_argument("more coefficients than the model has components"));
  }
  if (!a.allFinite() || !b.allFinite()) return error_to_js(invalid_argument("coefficients must be finite"));
  return mesh_to_js(model::caricature(*model_, a, b, factor));
}

val ModelHandle::complete(double sigma2_shape, double sigma2_texture) const {
  if (!example_) return error_to_js(invalid_argument("no example is set (call setExample first)"));
  if (Status s = check_sigma2(sigma2_shape); !s.ok()) return error_to_js(s);
  if (Status s = check_sigma2(sigma2_texture); !s.ok()) return error_to_js(s);
  auto c = fit::complete(example_mesh_, example_->at(sigma2_shape, sigma2_texture));
  if (!c.ok()) return error_to_js(c.status());
  val out = val::object();
  out.set("mesh", mesh_to_js(c->mesh));
  out.set("observed", val(emscripten::typed_memory_view(static_cast<std::size_t>(c->observed.size()), c->observed.data()))
                          .call<val>("slice"));
  return out;
}

val ModelHandle::export_mesh(const val& mesh, const std::string& format, const val& pose) const {
  if (!model_) return not_loaded();
  auto m = mesh_from_js(mesh);
  if (!m.ok()) return error_to_js(m.status());
  mesh::Mesh out = std::move(m).value();
  double mpu = io::meters_per_unit(model_->unit);  // metres per unit of what is written
  if (present(pose)) {
    fit::Pose p;
    p.scale = pose["scale"].as<double>();
    const VectorXd r = doubles_from_js(pose["rotation"]), t = doubles_from_js(pose["translation"]);
    if (!(p.scale > 0.0) || !std::isfinite(p.scale) || r.size() != 9 || t.size() != 3 || !r.allFinite() || !t.allFinite()) {
      return error_to_js(invalid_argument("the scan's pose must be { scale > 0, rotation: 9 numbers (row-major), translation: 3 }"));
    }
    p.rotation = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(r.data());
    p.translation = t;
    out = fit::to_scan_frame(out, p);
    mpu = fit::nearest_scan_meters_per_unit(model_->unit, p);
  }
  if (format == "glb") {
    auto glb = io::mesh_to_glb(out, mpu);
    if (!glb.ok()) return error_to_js(glb.status());
    return bytes_to_js(*glb);
  }
  if (format == "ply") {
    auto ply = io::write_ply_bytes(out);
    if (!ply.ok()) return error_to_js(ply.status());
    return bytes_to_js(*ply);
  }
  if (format == "obj") {
    auto obj = io::write_obj_text(out);
    if (!obj.ok()) return error_to_js(obj.status());
    return bytes_to_js(std::vector<std::uint8_t>(obj->begin(), obj->end()));
  }
  return error_to_js(invalid_argument("unknown export format '" + format + "' (expected glb, ply or obj)"));
}

val read_ply(const val& bytes, const std::string& name) {
  auto m = io::read_ply_bytes(bytes_from_js(bytes), name);
  if (!m.ok()) return error_to_js(m.status());
  return mesh_to_js(*m);
}

}  // namespace rmorph::wasm
