// Measurement of issue 9: dense correspondence by every method of core/fit/correspond on synth scans
// with ground truth, and for the image methods the flow itself against the true flow. A plain program:
//   rmorph_bench_correspond [source=procedural|ict] [examples=60] [scans=3] [window=4] [regularization=1e-3]
//                           [levels=0] [ict=path|-] [exaggerate=1] [texture=0] [detail=1]
// The model is built (plain PCA, eq. 1 without registration) from `examples` faces of the class in true
// correspondence with 0.2 mm of isotropic noise per coordinate, σ² by eq. 9 on 6 more; the scans are
// unseen faces, 5,000–7,000 vertices, 30 % missing, ±15°, 0.2 mm normal noise (the test's setting,
// tests/fit/test_correspond.cpp, without its bumps); `exaggerate` multiplies their true shape
// coefficients (synth::ScanOptions::exaggerate: 2 is a caricature, further outside a small model's
// span). The procedural class has 12 true modes, so a model of 60 faces spans it; the ICT class
// (../shared/data, optional) has 100, so such a model does not. `texture` > 0 gives the scans a texture
// image of that many texels a side with skin detail of strength `detail` fixed to the surface
// (synth::ScanOptions::texture_size, issue 18 item 2); the model's colour stays per vertex.
//
// Per method: the correspondence error over the claimed vertices (mean / 95 % / max, millimetres), the
// fraction found and the seconds per scan; and the baseline the issue measures against, closest points
// from the model's mean placed by the generator's true pose (closest-true-pose, 10 mm gate), with every
// method's mean error as a ratio of it. For zero-flow and fit+flow also, in pixels of the 256² image and averaged over the
// claimed vertices: |t|, the true image displacement from the approximation vertex p to its true scan
// point; |e|, the displacement the method chose (ψ⁻¹(p + v) projected back, minus p); |e − t|. Then
// fit+flow's data term (eq. 3, correspond's default weights) at those vertices, for r and for the colours:
// at zero flow, at the true displacement and at the flow's choice. A flow can only find the truth where
// the truth has the lower data term.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "rmorph/eval/correspondence.hpp"
#include "rmorph/fit/correspond.hpp"
#include "rmorph/io/file.hpp"
#include "rmorph/model/linear_model.hpp"
#include "rmorph/param/cylinder.hpp"
#include "rmorph/synth/face_class.hpp"
#include "rmorph/synth/scan.hpp"
#include "rmorph/synth/simple_face.hpp"
#include "bench_util.hpp"

using namespace rmorph;

namespace {

int fail(const Status& s) {
  std::fprintf(stderr, "rmorph_bench_correspond: %s\n", s.message().c_str());
  return 1;
}

/// Bilinear sample of every channel of `im` at (x, y); false unless the four pixels around it are covered.
bool sample(const param::Image& im, double x, double y, std::vector<double>* out) {
  if (!std::isfinite(x) || !std::isfinite(y)) return false;
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  if (x0 < 0 || y0 < 0 || x0 + 1 >= im.width || y0 + 1 >= im.height) return false;
  for (int dy = 0; dy < 2; ++dy)
    for (int dx = 0; dx < 2; ++dx)
      if (!im.covered(y0 + dy, x0 + dx)) return false;
  const double fx = x - x0, fy = y - y0;
  out->resize(static_cast<std::size_t>(im.channels));
  for (int c = 0; c < im.channels; ++c) {
    (*out)[static_cast<std::size_t>(c)] = (1 - fy) * ((1 - fx) * im.at(c, y0, x0) + fx * im.at(c, y0, x0 + 1)) +
                                          fy * ((1 - fx) * im.at(c, y0 + 1, x0) + fx * im.at(c, y0 + 1, x0 + 1));
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string source = argc > 1 ? argv[1] : "procedural";
  const int examples = argc > 2 ? std::max(2, std::atoi(argv[2])) : 60;
  const int scans = argc > 3 ? std::max(1, std::atoi(argv[3])) : 3;
  const double window = argc > 4 ? std::atof(argv[4]) : 4.0;
  const double regularization = argc > 5 ? std::atof(argv[5]) : 1e-3;
  const int levels = argc > 6 ? std::max(0, std::atoi(argv[6])) : 0;
  const std::string ict_path = argc > 7 && std::string(argv[7]) != "-" ? argv[7] : RMORPH_DEFAULT_ICT;
  const double exaggerate = argc > 8 ? std::atof(argv[8]) : 1.0;
  const int texture = argc > 9 ? std::max(0, std::atoi(argv[9])) : 0;
  const double detail = argc > 10 ? std::atof(argv[10]) : 1.0;
  if (source != "procedural" && source != "ict") return fail(invalid_argument("source must be procedural or ict"));

  StatusOr<synth::FaceClass> fc = [&]() -> StatusOr<synth::FaceClass> {
    if (source == "procedural") {
      synth::ProceduralClassOptions o;
      o.columns = 64;  // the test's class: 4,096 vertices
      o.rows = 64;
      return synth::procedural_face_class(o);
    }
    RMORPH_ASSIGN_OR_RETURN(const auto bytes, io::read_file(ict_path));
    return synth::ict_face_class(bytes, ict_path);
  }();
  if (!fc.ok()) return fail(fc.status());

  // The model: `examples` noisy faces in true correspondence, σ² on 6 more (eq. 9).
  synth::Rng rng(77);
  const auto draw = [&] {
    VectorXd a(fc->shape_components()), b(fc->color_components());
    for (auto& x : a) x = rng.gaussian();
    for (auto& x : b) x = rng.gaussian();
    mesh::Mesh f = fc->instance(a, b);
    for (Eigen::Index i = 0; i < f.positions.size(); ++i) f.positions.data()[i] += static_cast<float>(0.0002 * rng.gaussian());
    return f;
  };
  std::vector<mesh::Mesh> faces;
  for (int i = 0; i < examples; ++i) faces.push_back(draw());
  auto model = model::build_model(faces);
  if (!model.ok()) return fail(model.status());
  MatrixXf heldout(model->shape.dim(), 6);
  for (int i = 0; i < 6; ++i) heldout.col(i) = model::flatten(draw().positions);
  const auto sigma2 = model::estimate_sigma2_heldout(model->shape, heldout);
  if (!sigma2.ok()) return fail(sigma2.status());
  model->shape.sigma2 = *sigma2;
  model->texture.sigma2 = 1e-4;
  const auto frame = param::frame_from_mesh(model::mean_mesh(*model), {});
  if (!frame.ok()) return fail(frame.status());
  std::printf("class %s (%d shape modes, %lld vertices), model of %d faces, sigma2 %.3g mm^2; flow window %.3g px, "
              "regularization %.3g, levels %d\n",
              source.c_str(), fc->shape_components(), static_cast<long long>(fc->num_vertices()), examples,
              *sigma2 * 1e6, window, regularization, levels);

  const std::vector<fit::CorrespondMethod> methods = {
      fit::CorrespondMethod::kClosestMean, fit::CorrespondMethod::kReferenceFlow, fit::CorrespondMethod::kZeroFlow,
      fit::CorrespondMethod::kFitOnly, fit::CorrespondMethod::kFitRefine, fit::CorrespondMethod::kFitFlow};
  // Row methods.size(): the baseline, closest points from the model's mean placed in the scan by the
  // generator's true pose (no alignment, no fit; 10 mm gate).
  const std::size_t rows = methods.size() + 1;
  std::vector<std::vector<double>> mean(rows), p95(rows), worst(rows), found(rows), seconds(rows);
  // Per method and scan: the ratio of its mean error to the baseline's on the vertices both claim (the
  // baseline claims more, near the edges, where errors are larger).
  std::vector<std::vector<double>> common_ratio(methods.size());
  const auto vertex_errors = [](const mesh::Mesh& warped, const Matrix3Xf& truth) {
    std::vector<double> e(static_cast<std::size_t>(warped.num_vertices()), -1.0);
    for (Eigen::Index i = 0; i < warped.num_vertices(); ++i)
      if (warped.is_valid(i)) e[static_cast<std::size_t>(i)] = (warped.positions.col(i) - truth.col(i)).norm();
    return e;
  };
  std::vector<std::vector<double>> true_px(rows), chosen_px(rows), error_px(rows);
  // fit+flow's data term (eq. 3) per vertex: [r, colour] × [zero flow, true displacement, the flow's choice].
  std::vector<std::vector<double>> data_term(6);
  synth::ScanOptions so;
  so.min_vertices = 5000;
  so.max_vertices = 7000;
  so.missing = 0.3;
  so.rotate_deg = 15;
  so.exaggerate = exaggerate;
  so.texture_size = texture;
  so.detail = detail;
  if (texture > 0) std::printf("scans textured: %d x %d texels, detail %.3g\n", texture, texture, detail);
  for (int s = 0; s < scans; ++s) {
    const auto scan = synth::make_scan(*fc, so, 71 + static_cast<std::uint64_t>(s));
    if (!scan.ok()) return fail(scan.status());
    std::vector<double> base_err;
    {
      const Eigen::Matrix4d t = scan->transform();
      const auto c = synth::closest_in_true_pose(model::mean_mesh(*model), Eigen::Matrix4d::Identity(), scan->mesh, t,
                                                 0.010 * so.unit_factor);
      if (!c.ok()) return fail(c.status());
      mesh::Mesh in_model = *c;  // back into the model's (the class's) frame
      const Eigen::Matrix4d inv = t.inverse();
      for (Eigen::Index i = 0; i < in_model.num_vertices(); ++i)
        in_model.positions.col(i) = (inv * c->positions.col(i).cast<double>().homogeneous()).head<3>().cast<float>();
      const auto e = eval::correspondence_error(in_model, scan->face.positions);
      if (!e.ok()) return fail(e.status());
      base_err = vertex_errors(in_model, scan->face.positions);
      const std::size_t b = methods.size();
      mean[b].push_back(e->mean * 1e3);
      p95[b].push_back(e->p95 * 1e3);
      worst[b].push_back(e->max * 1e3);
      found[b].push_back(e->claimed_fraction);
      seconds[b].push_back(0.0);
    }
    for (std::size_t m = 0; m < methods.size(); ++m) {
      fit::CorrespondOptions o;
      o.method = methods[m];
      o.flow.window_sigma = window;
      o.flow.regularization = regularization;
      o.flow.levels = levels;
      const auto t0 = bench::Clock::now();
      const auto c = fit::correspond(*model, scan->mesh, o);
      if (!c.ok()) return fail(c.status());
      seconds[m].push_back(bench::since(t0));
      const auto e = eval::correspondence_error(c->warped, scan->face.positions);
      if (!e.ok()) return fail(e.status());
      {
        const std::vector<double> me = vertex_errors(c->warped, scan->face.positions);
        double sm = 0, sb = 0;
        for (std::size_t i = 0; i < me.size(); ++i) {
          if (me[i] < 0 || base_err[i] < 0) continue;
          sm += me[i];
          sb += base_err[i];
        }
        common_ratio[m].push_back(sb > 0 ? sm / sb : 0.0);
      }
      mean[m].push_back(e->mean * 1e3);
      p95[m].push_back(e->p95 * 1e3);
      worst[m].push_back(e->max * 1e3);
      found[m].push_back(e->claimed_fraction);
      if (methods[m] != fit::CorrespondMethod::kZeroFlow && methods[m] != fit::CorrespondMethod::kFitFlow) continue;
      mesh::Mesh truth = c->fit.approximation;
      truth.positions = scan->face.positions;
      const Eigen::Matrix2Xd pa = param::project_vertices(c->fit.approximation, *frame);
      const Eigen::Matrix2Xd pt = param::project_vertices(truth, *frame);
      const Eigen::Matrix2Xd pw = param::project_vertices(c->warped, *frame);
      double st = 0, sc = 0, se = 0;
      int count = 0;
      for (Eigen::Index i = 0; i < pa.cols(); ++i) {
        if (!c->warped.valid[i]) continue;
        const Eigen::Vector2d t = pt.col(i) - pa.col(i), chosen = pw.col(i) - pa.col(i);
        if (!t.allFinite() || !chosen.allFinite()) continue;
        st += t.norm();
        sc += chosen.norm();
        se += (chosen - t).norm();
        ++count;
      }
      true_px[m].push_back(st / std::max(count, 1));
      chosen_px[m].push_back(sc / std::max(count, 1));
      error_px[m].push_back(se / std::max(count, 1));
      if (methods[m] == fit::CorrespondMethod::kFitFlow) {
        // Eq. 3 at the vertices, with correspond's weights (defaults: r 1 / mm², colour 1 / 0.05²).
        const auto ai = param::rasterize(c->fit.approximation, *frame);
        if (!ai.ok()) return fail(ai.status());
        const auto si = param::Parameterization::build(c->pose.inverse().apply(scan->mesh), *frame);
        if (!si.ok()) return fail(si.status());
        const std::vector<double> w = fit::flow_channel_weights(o, fit::meters_per_unit(model->unit));
        std::vector<double> sum(6, 0.0), a, at_zero, at_truth, at_chosen;
        int n = 0;
        for (Eigen::Index i = 0; i < pa.cols(); ++i) {
          if (!c->warped.valid[i] || !sample(ai->image, pa(0, i), pa(1, i), &a) ||
              !sample(si->image(), pa(0, i), pa(1, i), &at_zero) || !sample(si->image(), pt(0, i), pt(1, i), &at_truth) ||
              !sample(si->image(), pw(0, i), pw(1, i), &at_chosen)) {
            continue;
          }
          const std::vector<double>* at[3] = {&at_zero, &at_truth, &at_chosen};
          for (int k = 0; k < 3; ++k) {
            for (std::size_t ch = 0; ch < a.size(); ++ch) {
              const double d = (*at[k])[ch] - a[ch];
              sum[static_cast<std::size_t>(ch == 0 ? k : 3 + k)] += w[ch] * d * d;
            }
          }
          ++n;
        }
        for (std::size_t k = 0; k < 6; ++k) data_term[k].push_back(sum[k] / std::max(n, 1));
      }
    }
  }
  std::printf("%-17s %9s %9s %9s %7s %7s %8s %8s %8s   (medians over %d scans)\n", "method", "mean mm", "p95 mm",
              "max mm", "found", "s/scan", "|t| px", "|e| px", "|e-t| px", scans);
  for (std::size_t m = 0; m < rows; ++m) {
    std::printf("%-17s %9.3f %9.3f %9.3f %7.3f %7.2f", m < methods.size() ? fit::method_name(methods[m]) : "closest-true-pose",
                bench::median(mean[m]), bench::median(p95[m]), bench::median(worst[m]), bench::median(found[m]),
                bench::median(seconds[m]));
    if (!true_px[m].empty()) {
      std::printf(" %8.3f %8.3f %8.3f", bench::median(true_px[m]), bench::median(chosen_px[m]),
                  bench::median(error_px[m]));
    }
    std::printf("\n");
  }
  const double base = bench::median(mean[methods.size()]);
  std::printf("ratio of mean errors to closest-true-pose:");
  for (std::size_t m = 0; m < methods.size(); ++m)
    std::printf(" %s %.2f", fit::method_name(methods[m]), bench::median(mean[m]) / base);
  std::printf("\non the vertices both claim (median over the scans):");
  for (std::size_t m = 0; m < methods.size(); ++m)
    std::printf(" %s %.2f", fit::method_name(methods[m]), bench::median(common_ratio[m]));
  std::printf("\n");
  std::printf("fit+flow's data term (eq. 3) per vertex, r weighted 1 / mm^2 and colour 1 / 0.05^2 (medians):\n");
  std::printf("%-8s %12s %12s %12s\n", "channel", "zero flow", "true flow", "its flow");
  for (int ch = 0; ch < 2; ++ch) {
    std::printf("%-8s %12.4g %12.4g %12.4g\n", ch == 0 ? "r" : "colour", bench::median(data_term[3 * ch]),
                bench::median(data_term[3 * ch + 1]), bench::median(data_term[3 * ch + 2]));
  }
  return 0;
}
