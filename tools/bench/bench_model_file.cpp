// Benchmark of the model GLB's target storage (issue 19: big models that load fast). Synthetic models of
// the sizes the issue names, with smooth content (each component a sum of Gaussian bumps over a dome,
// coarser for the large components, as PCA components of faces are; orthogonalized by modified
// Gram–Schmidt): "50k" = 50,176 vertices (a 224 × 224 grid) × 199 shape + 199 colour components, and
// "bfm2019" = 58,203 vertices × 199 shape + 199 colour + 100 expression components, in mm.
//
//   rmorph_bench_model_file [50k|bfm2019|both] [OUT_DIR] [faces]
//
// Per storage (float32, int16, compact = int16 + meshopt): the GLB's size and its ratio to float32,
// write and read times (model_to_glb / model_from_glb, medians of 3, in this process), and the
// quantization error: over `faces` random faces (α, β, γ ~ N(0, I), default 50) and the ±3σ extremes of
// each of the 10 largest components, the largest |Δ| of any vertex coordinate (mm) and colour. With
// OUT_DIR the GLBs are written there as model_SIZE_STORAGE.glb, with example_SIZE.ply (a random face of
// the model with its left quarter missing), which the page benchmark tests/web/perf-model-file.mjs opens.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "bench_util.hpp"
#include "rmorph/io/file.hpp"
#include "rmorph/io/model_file.hpp"
#include "rmorph/io/ply.hpp"
#include "rmorph/synth/simple_face.hpp"

using namespace rmorph;
using bench::Clock;
using bench::median;
using bench::since;

namespace {

struct Size {
  const char* name;
  int columns, vertices, ks, kt, ke;
};

/// Columns of smooth fields over the (u, v) of each vertex: component j is a sum of 12 bumps whose
/// radius shrinks with j; three independent fields per component (x, y, z or R, G, B).
MatrixXf smooth_basis(const Eigen::Matrix2Xf& uv, int k, double first_std, double decay, synth::Rng& rng) {
  const Eigen::Index n = uv.cols();
  MatrixXd c(3 * n, k);
  for (int j = 0; j < k; ++j) {
    const double radius = 0.5 / (1.0 + j / 8.0);
    for (int axis = 0; axis < 3; ++axis) {
      double cu[12], cv[12], a[12];
      for (int b = 0; b < 12; ++b) cu[b] = 2 * rng.uniform() - 1, cv[b] = 2 * rng.uniform() - 1, a[b] = rng.gaussian();
      for (Eigen::Index i = 0; i < n; ++i) {
        double f = 0;
        for (int b = 0; b < 12; ++b) {
          const double du = uv(0, i) - cu[b], dv = uv(1, i) - cv[b];
          f += a[b] * std::exp(-(du * du + dv * dv) / (radius * radius));
        }
        c(3 * i + axis, j) = f;
      }
    }
  }
  // Modified Gram–Schmidt, then column j scaled to norm w_j = first_std · √n · exp(−j / decay).
  for (int j = 0; j < k; ++j) {
    for (int i = 0; i < j; ++i) c.col(j) -= c.col(i).dot(c.col(j)) * c.col(i);
    c.col(j).normalize();
  }
  for (int j = 0; j < k; ++j) c.col(j) *= first_std * std::sqrt(static_cast<double>(n)) * std::exp(-j / decay);
  return c.cast<float>();
}

model::MorphableModel make_model(const Size& s) {
  synth::Rng rng(19);
  const int rows = (s.vertices + s.columns - 1) / s.columns;
  Eigen::Matrix2Xf uv(2, s.vertices);
  model::MorphableModel m;
  m.unit = "mm";
  m.generator = std::string("rmorph_bench_model_file ") + s.name;
  m.shape.mean.resize(3 * s.vertices);
  for (int i = 0; i < s.vertices; ++i) {
    const float u = 2.0f * static_cast<float>(i % s.columns) / static_cast<float>(s.columns - 1) - 1.0f;
    const float v = 2.0f * static_cast<float>(i / s.columns) / static_cast<float>(rows - 1) - 1.0f;
    uv.col(i) = Eigen::Vector2f(u, v);
    m.shape.mean.segment<3>(3 * i) = Vector3f(75.0f * u, 110.0f * v, 60.0f * std::sqrt(std::max(0.0f, 1 - 0.7f * u * u - 0.3f * v * v)));
  }
  std::vector<Eigen::Vector3i> tris;
  for (int r = 0; r + 1 < rows; ++r) {
    for (int c = 0; c + 1 < s.columns; ++c) {
      const int a = r * s.columns + c, b = a + 1, d = a + s.columns, e = d + 1;
      if (e < s.vertices) tris.emplace_back(a, b, e), tris.emplace_back(a, e, d);
    }
  }
  m.triangles.resize(3, static_cast<Eigen::Index>(tris.size()));
  for (std::size_t t = 0; t < tris.size(); ++t) m.triangles.col(static_cast<Eigen::Index>(t)) = tris[t];
  const auto part = [&](model::LinearModel* lm, int k, double first_std, double decay, float mean) {
    lm->basis = smooth_basis(uv, k, first_std, decay, rng);
    lm->w.resize(k);
    for (int j = 0; j < k; ++j) lm->w[j] = static_cast<double>(lm->basis.col(j).norm());
    if (lm->mean.size() == 0) lm->mean = VectorXf::Constant(3 * s.vertices, mean);
    lm->sigma2 = 1e-3 * lm->w[k - 1] * lm->w[k - 1] / (3.0 * s.vertices);
  };
  part(&m.shape, s.ks, 4.0, 40.0, 0.0f);  // the first component: 4 mm rms per coordinate
  part(&m.texture, s.kt, 0.05, 40.0, 0.45f);
  if (s.ke > 0) {
    m.expression.mean = VectorXf::Zero(3 * s.vertices);
    part(&m.expression, s.ke, 2.0, 25.0, 0.0f);
  }
  m.num_examples = 200;
  return m;
}

/// Largest |Δ| of positions and colours between the two models' instances.
std::pair<double, double> instance_error(const model::MorphableModel& a, const model::MorphableModel& b,
                                         const VectorXd& alpha, const VectorXd& beta, const VectorXd& gamma) {
  const mesh::Mesh x = model::instance(a, alpha, beta, gamma), y = model::instance(b, alpha, beta, gamma);
  return {(x.positions - y.positions).cwiseAbs().maxCoeff(), (x.colors - y.colors).cwiseAbs().maxCoeff()};
}

void run(const Size& s, const std::string& out_dir, int faces) {
  const auto t0 = Clock::now();
  const model::MorphableModel m = make_model(s);
  std::printf("%s: %d vertices, %lld shape + %lld colour + %lld expression components (made in %.1f s)\n", s.name,
              s.vertices, static_cast<long long>(m.shape.components()), static_cast<long long>(m.texture.components()),
              static_cast<long long>(m.expression.components()), since(t0));
  const struct {
    const char* name;
    io::TargetStorage storage;
  } kinds[] = {{"float32", io::TargetStorage::kFloat32}, {"int16", io::TargetStorage::kInt16},
               {"compact", io::TargetStorage::kCompact}};
  double float_bytes = 0;
  if (!out_dir.empty()) {
    synth::Rng rng(7);
    VectorXd a(m.shape.components()), b(m.texture.components());
    for (Eigen::Index i = 0; i < a.size(); ++i) a[i] = rng.gaussian();
    for (Eigen::Index i = 0; i < b.size(); ++i) b[i] = rng.gaussian();
    mesh::Mesh ex = model::instance(m, a, b);
    ex.colors = ex.colors.cwiseMax(0.0f).cwiseMin(1.0f);
    ex.valid = MaskX::Ones(ex.num_vertices());
    for (Eigen::Index v = 0; v < ex.num_vertices(); ++v) {
      if (v % s.columns < s.columns / 4) ex.valid[v] = 0;
    }
    const Status w = io::write_ply(out_dir + "/example_" + s.name + ".ply", ex);
    if (!w.ok()) std::fprintf(stderr, "%s\n", w.message().c_str());
  }
  std::printf("  %-8s %10s %7s %9s %9s %12s %12s\n", "storage", "MB", "ratio", "write s", "read s", "max |dx| mm",
              "max |dcolor|");
  for (const auto& kind : kinds) {
    io::GlbWriteOptions options;
    options.targets = kind.storage;
    std::vector<double> tw, tr;
    std::vector<std::uint8_t> glb;
    for (int r = 0; r < 3; ++r) {
      const auto a = Clock::now();
      auto g = io::model_to_glb(m, options);
      tw.push_back(since(a));
      if (!g.ok()) {
        std::fprintf(stderr, "%s\n", g.status().message().c_str());
        std::exit(1);
      }
      glb = std::move(*g);
    }
    StatusOr<model::MorphableModel> back = invalid_argument("unread");
    for (int r = 0; r < 3; ++r) {
      const auto a = Clock::now();
      back = io::model_from_glb(glb, "bench.glb");
      tr.push_back(since(a));
      if (!back.ok()) {
        std::fprintf(stderr, "%s\n", back.status().message().c_str());
        std::exit(1);
      }
    }
    if (kind.storage == io::TargetStorage::kFloat32) float_bytes = static_cast<double>(glb.size());
    synth::Rng rng(5);
    double dx = 0, dc = 0;
    const auto gauss = [&](Eigen::Index k) {
      VectorXd v(k);
      for (Eigen::Index i = 0; i < k; ++i) v[i] = rng.gaussian();
      return v;
    };
    for (int f = 0; f < faces; ++f) {
      const auto [x, c] = instance_error(m, *back, gauss(m.shape.components()), gauss(m.texture.components()),
                                         gauss(m.expression.components()));
      dx = std::max(dx, x), dc = std::max(dc, c);
    }
    for (int j = 0; j < 10; ++j) {
      for (const double sign : {-3.0, 3.0}) {
        VectorXd a = VectorXd::Zero(m.shape.components()), b = VectorXd::Zero(m.texture.components());
        a[j] = sign, b[j] = sign;
        const auto [x, c] = instance_error(m, *back, a, b, VectorXd());
        dx = std::max(dx, x), dc = std::max(dc, c);
      }
    }
    std::printf("  %-8s %10.2f %7.3f %9.3f %9.3f %12.5f %12.6f\n", kind.name, static_cast<double>(glb.size()) / 1e6,
                static_cast<double>(glb.size()) / float_bytes, median(tw), median(tr), dx, dc);
    if (!out_dir.empty()) {
      const std::string path = out_dir + "/model_" + s.name + "_" + kind.name + ".glb";
      const Status w = io::write_file_atomic(path, std::span<const std::uint8_t>(glb.data(), glb.size()));
      if (!w.ok()) std::fprintf(stderr, "%s\n", w.message().c_str());
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  const std::string which = argc > 1 ? argv[1] : "both";
  const std::string out_dir = argc > 2 ? argv[2] : "";
  const int faces = argc > 3 ? std::max(1, std::atoi(argv[3])) : 50;
  const Size sizes[] = {{"50k", 224, 50176, 199, 199, 0}, {"bfm2019", 243, 58203, 199, 199, 100}};
  for (const Size& s : sizes) {
    if (which == "both" || which == s.name) run(s, out_dir, faces);
  }
  return 0;
}
