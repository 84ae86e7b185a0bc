// Dense correspondence by fitting, cylindrical projection and optical flow on the overlap: the paper's
// algorithm, steps 4–6 (sec. 4), with the registration of sec. 2.2 (Vetter & Blanz 1998; Blanz & Vetter
// 1999 for the cylindrical (r, R, G, B) images). See correspond.hpp.
#include "rmorph/fit/correspond.hpp"

#include <chrono>
#include <cmath>
#include <string>
#include <utility>

namespace rmorph::fit {
namespace {



/// Bilinear sample of a row-major field at (x, y), clamped to the grid.
double bilinear(const std::vector<float>& f, int w, int h, double x, double y) {
  x = std::clamp(x, 0.0, static_cast<double>(w - 1));
  y = std::clamp(y, 0.0, static_cast<double>(h - 1));
  const int x0 = std::min(static_cast<int>(x), w - 2 < 0 ? 0 : w - 2);
  const int y0 = std::min(static_cast<int>(y), h - 2 < 0 ? 0 : h - 2);
  const int x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
  const double fx = x - x0, fy = y - y0;
  const auto at = [&](int xx, int yy) { return static_cast<double>(f[static_cast<std::size_t>(yy) * w + xx]); };
  return (1 - fy) * ((1 - fx) * at(x0, y0) + fx * at(x1, y0)) + fy * ((1 - fx) * at(x0, y1) + fx * at(x1, y1));
}

}  // namespace

const char* method_name(CorrespondMethod method) {
  switch (method) {
    case CorrespondMethod::kFitFlow: return "fit+flow";
    case CorrespondMethod::kFitOnly: return "fit-only";
    case CorrespondMethod::kFitRefine: return "fit+refine";
    case CorrespondMethod::kZeroFlow: return "zero-flow";
    case CorrespondMethod::kClosestMean: return "closest-mean";
    case CorrespondMethod::kReferenceFlow: return "reference-flow";
  }
  return "?";
}

bool parse_method(const std::string& name, CorrespondMethod& method) {
  for (const CorrespondMethod m : {CorrespondMethod::kFitFlow, CorrespondMethod::kFitOnly, CorrespondMethod::kFitRefine,
                                   CorrespondMethod::kZeroFlow, CorrespondMethod::kClosestMean,
                                   CorrespondMethod::kReferenceFlow}) {
    if (name == method_name(m)) {
      method = m;
      return true;
    }
  }
  return false;
}

std::vector<double> flow_channel_weights(const CorrespondOptions& options, double meters_per_unit) {
  if (!options.flow.channel_weights.empty()) return options.flow.channel_weights;
  const double mm = 0.001 / meters_per_unit;  // 1 mm in model units
  const double wc = options.color_weight * options.color_weight / (0.05 * 0.05);
  return {1.0 / (mm * mm), wc, wc, wc};
}

StatusOr<Correspondence> correspond(const model::MorphableModel& model, const mesh::Mesh& scan,
                                    const CorrespondOptions& options, const std::string& scan_name,
                                    ProgressSink* progress, const CancelToken* cancel) {
  RMORPH_ASSIGN_OR_RETURN(auto prepared, PreparedModel::create(model));
  return correspond(std::move(prepared), scan, options, scan_name, progress, cancel);
}

StatusOr<Correspondence> correspond(std::shared_ptr<const PreparedModel> prepared, const mesh::Mesh& scan,
                                    const CorrespondOptions& options, const std::string& scan_name,
                                    ProgressSink* progress, const CancelToken* cancel) {
  if (!prepared) return invalid_argument("correspond: no prepared model");
  const model::MorphableModel& model = prepared->model();
  const CorrespondMethod method = options.method;
  const bool model_fit = method == CorrespondMethod::kFitFlow || method == CorrespondMethod::kFitOnly ||
                         method == CorrespondMethod::kFitRefine || method == CorrespondMethod::kZeroFlow;
  FitOptions fo = options.fit;
  // The pose alone (rigid alignment refined on the mean) for the alignment-only methods, and for the
  // refinement of a reference without components (ReferenceModel): the reference deformed onto the scan.
  if (!model_fit || (method == CorrespondMethod::kFitRefine && model.shape.components() == 0)) fo.max_components = 0;
  const double mpu = meters_per_unit(model.unit);
  if (mpu == 0.0) return invalid_argument("correspond: the model's unit \"" + model.unit + "\" is not m, cm or mm");
  Correspondence out;
  RMORPH_ASSIGN_OR_RETURN(out.fit, fit(prepared, scan, fo, scan_name, progress, cancel));
  out.pose = out.fit.pose;
  const Eigen::Index n = model.num_vertices();
  if (method == CorrespondMethod::kFitOnly || method == CorrespondMethod::kClosestMean) {
    out.warped = out.fit.warped;
    out.found_fraction = out.fit.matched_fraction;
    return out;
  }
  if (is_cancelled(cancel)) return cancelled("correspond cancelled");
  if (method == CorrespondMethod::kFitRefine) {
    RefineOptions ro = options.refine;
    ro.scan_inside_out = out.fit.scan_inside_out;
    const mesh::Mesh scan_m = out.pose.inverse().apply(scan);  // the scan in the model's frame and unit
    // Pulled by the scan: the vertices the fit matched (its overlap). The refinement moves correspondences
    // along the scan; it does not widen the overlap, where a loose gate would catch other parts of the face.
    mesh::Mesh approximation = out.fit.approximation;
    approximation.valid = out.fit.warped.valid;
    RMORPH_ASSIGN_OR_RETURN(Refinement r, refine(approximation, scan_m, mpu, ro, scan_name, progress, cancel));
    out.warped = std::move(r.warped);
    out.found_fraction = r.found_fraction;
    out.refine = std::move(r.steps);
    out.refine_seconds = r.seconds;
    return out;
  }
  const auto t0 = std::chrono::steady_clock::now();

  // Images in the frame of the model's mean (shared by every scan of this model).
  const mesh::Mesh mean = model::mean_mesh(model);
  RMORPH_ASSIGN_OR_RETURN(const param::CylinderFrame frame, param::frame_from_mesh(mean, options.frame));
  const mesh::Mesh scan_m = out.pose.inverse().apply(scan);  // the scan in the model's frame and unit
  auto scan_param = param::Parameterization::build(scan_m, frame);
  if (!scan_param.ok()) return scan_param.status().with_context(scan_name);
  const mesh::Mesh* approximation = &out.fit.approximation;  // kReferenceFlow: α = 0, the mean (with β)
  mesh::Mesh textured;  // the approximation with options.approximation_texture, when given
  if (options.approximation_texture) {
    RMORPH_RETURN_IF_ERROR(mesh::validate(*options.approximation_texture, approximation->num_triangles()).with_context(
        "correspond: the approximation's texture"));
    textured = *approximation;
    textured.texture = options.approximation_texture;
    approximation = &textured;
  }
  const mesh::Mesh& target = *approximation;
  RMORPH_ASSIGN_OR_RETURN(const param::CylImage target_image, param::rasterize(target, frame));
  report_progress(progress, "flow", 0.0, "cylindrical images");

  flow::FlowField v = flow::FlowField::zeros(frame.width, frame.height);
  if (method != CorrespondMethod::kZeroFlow) {
    flow::FlowOptions flo = options.flow;
    flo.channel_weights = flow_channel_weights(options, mpu);
    RMORPH_ASSIGN_OR_RETURN(v, flow::compute_flow(target_image.image, scan_param->image(), flo, nullptr, &out.flow,
                                                  progress, cancel));
  } else {
    std::fill(v.valid.begin(), v.valid.end(), 1);
  }

  // Step 6: every reference vertex to ψ⁻¹(p + v(p)) on the scan.
  const Eigen::Matrix2Xd p = param::project_vertices(target, frame);
  const Eigen::Matrix3Xd cyl = param::cylinder_coordinates(target, frame);
  const double occlusion = options.occlusion_mm * 0.001 / mpu;
  const int w = frame.width, h = frame.height;
  out.warped.positions = Matrix3Xf::Zero(3, n);
  out.warped.triangles = model.triangles;
  out.warped.valid = MaskX::Zero(n);
  const bool colors = scan.has_colors() || scan.has_texture();
  if (colors) out.warped.colors = Matrix3Xf::Zero(3, n);
  const param::Image& ti = target_image.image;
  Eigen::Index found = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    out.warped.positions.col(i) = target.positions.col(i);  // placeholder where missing
    const double x = p(0, i), y = p(1, i);
    if (!std::isfinite(x) || !std::isfinite(y)) continue;
    const int px = static_cast<int>(std::lround(x)), py = static_cast<int>(std::lround(y));
    if (px < 0 || py < 0 || px >= w || py >= h) continue;
    const std::size_t pix = static_cast<std::size_t>(py) * w + px;
    if (!ti.mask[pix] || ti.data[pix] - cyl(2, i) > occlusion) continue;  // channel 0 is r: hidden vertex
    if (!v.valid[pix]) continue;
    const Eigen::Vector2d q(x + bilinear(v.u, w, h, x, y), y + bilinear(v.v, w, h, x, y));
    const auto sp = scan_param->inverse(q);
    if (!sp) continue;
    out.warped.positions.col(i) = sp->point.cast<float>();
    if (colors) out.warped.colors.col(i) = scan_param->color(*sp).value_or(Vector3f::Zero());  // texture or vertex colours
    out.warped.valid[i] = 1;
    ++found;
  }
  out.found_fraction = static_cast<double>(found) / static_cast<double>(n);
  out.flow_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  report_progress(progress, "flow", 1.0, "warped");
  return out;
}

StatusOr<ReferenceModel> reference_model(const mesh::Mesh& reference, bool with_texture, const std::string& name) {
  if (reference.has_mask() && reference.num_valid() != reference.num_vertices()) {
    return invalid_argument(name + " has missing vertices; a reference must have every vertex valid");
  }
  RMORPH_ASSIGN_OR_RETURN(const align::UnitGuess unit, align::guess_unit(reference));
  const bool metric = unit.unit == "m" || unit.unit == "cm" || unit.unit == "mm";
  const double scale = metric ? 1.0 : unit.units_per_metre / 1000.0;
  model::MorphableModel m;
  m.unit = metric ? unit.unit : std::string("mm");
  const Matrix3Xf positions = reference.positions / static_cast<float>(scale);
  m.shape.mean = model::flatten(positions);
  m.shape.basis = MatrixXf::Zero(m.shape.mean.size(), 0);
  if (with_texture && reference.has_colors()) {
    m.texture.mean = model::flatten(reference.colors);
    m.texture.basis = MatrixXf::Zero(m.texture.mean.size(), 0);
  }
  m.triangles = reference.triangles;
  m.num_examples = 1;
  m.generator = "reference mesh";
  return ReferenceModel{std::move(m), scale};
}

}  // namespace rmorph::fit
