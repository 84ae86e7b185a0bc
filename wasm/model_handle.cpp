#include "model_handle.hpp"

#include <cmath>
#include <limits>

#include "conversions.hpp"
#include "rmorph/io/model_file.hpp"
#include "rmorph/io/ply.hpp"
#include "rmorph/model/linear_model.hpp"

namespace rmorph::wasm {

using emscripten::val;

val ModelHandle::load(const val& bytes, const std::string& name) {
  auto model = io::model_from_glb(bytes_from_js(bytes), name);
  if (!model.ok()) return error_to_js(model.status());
  example_.reset();  // it points into the model it replaces
  model_ = std::make_unique<model::MorphableModel>(std::move(model).value());
  return val::undefined();
}

val ModelHandle::info() const {
  if (!model_) return error_to_js(invalid_argument("no model is loaded"));
  const model::MorphableModel& m = *model_;
  val out = val::object();
  out.set("vertices", static_cast<double>(m.num_vertices()));
  out.set("triangles", static_cast<double>(m.triangles.cols()));
  out.set("shapeComponents", static_cast<double>(m.shape.components()));
  out.set("textureComponents", static_cast<double>(m.texture.components()));
  out.set("sigma2Shape", m.shape.sigma2);
  out.set("sigma2Texture", m.texture.sigma2);
  out.set("unit", m.unit);
  out.set("examples", m.num_examples);
  out.set("generator", m.generator);
  out.set("shapeStddev", val(emscripten::typed_memory_view(static_cast<std::size_t>(m.shape.w.size()), m.shape.w.data()))
                             .call<val>("slice"));
  return out;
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
  auto r = model::Reconstructor::create(*model_, *example);
  if (!r.ok()) return error_to_js(r.status());
  example_ = std::move(r).value();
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

val read_ply(const val& bytes, const std::string& name) {
  auto m = io::read_ply_bytes(bytes_from_js(bytes), name);
  if (!m.ok()) return error_to_js(m.status());
  return mesh_to_js(*m);
}

}  // namespace rmorph::wasm
