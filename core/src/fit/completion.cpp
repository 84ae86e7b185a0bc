// Seamless completion of a partial scan by the model's approximation (the paper's sec. 5: "the original
// data where available, the reconstruction elsewhere"), by carrying the data-minus-model difference
// across the border as a fading membrane (a harmonic extension in the spirit of Pérez et al., "Poisson
// image editing", 2003, on the mesh graph). See completion.hpp.
#include "rmorph/fit/completion.hpp"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <queue>
#include <utility>
#include <vector>

namespace rmorph::fit {

StatusOr<Completion> complete(const mesh::Mesh& data, const mesh::Mesh& approximation, const CompletionOptions& options) {
  const Eigen::Index n = approximation.num_vertices();
  if (data.num_vertices() != n) {
    return invalid_argument("completion: the data has " + std::to_string(data.num_vertices()) +
                            " vertices, the approximation " + std::to_string(n));
  }
  if (approximation.num_triangles() == 0) return invalid_argument("completion: the approximation has no triangles");
  if (data.num_valid() == 0) return invalid_argument("completion: no vertex of the data is observed");
  const bool colors = approximation.has_colors();

  // Vertex adjacency with edge lengths (of the approximation, which is complete).
  std::vector<std::vector<std::pair<Eigen::Index, float>>> adj(static_cast<std::size_t>(n));
  for (Eigen::Index t = 0; t < approximation.num_triangles(); ++t) {
    const auto c = approximation.triangles.col(t);
    for (int j = 0; j < 3; ++j) {
      const Eigen::Index a = c[j], b = c[(j + 1) % 3];
      const float len = (approximation.positions.col(a) - approximation.positions.col(b)).norm();
      adj[static_cast<std::size_t>(a)].emplace_back(b, len);
      adj[static_cast<std::size_t>(b)].emplace_back(a, len);
    }
  }
  double width = options.blend_width;
  if (!(width > 0)) width = 0.05 * mesh::bounds(approximation).diagonal();

  // Dijkstra from all observed vertices: distance and nearest observed source.
  Completion out;
  out.observed = MaskX::Zero(n);
  out.distance = VectorXf::Constant(n, std::numeric_limits<float>::infinity());
  std::vector<Eigen::Index> source(static_cast<std::size_t>(n), -1);
  using Item = std::pair<float, Eigen::Index>;
  std::priority_queue<Item, std::vector<Item>, std::greater<>> queue;
  for (Eigen::Index i = 0; i < n; ++i) {
    if (!data.is_valid(i)) continue;
    out.observed[i] = 1;
    out.distance[i] = 0;
    source[static_cast<std::size_t>(i)] = i;
    queue.emplace(0.0f, i);
  }
  while (!queue.empty()) {
    const auto [d, v] = queue.top();
    queue.pop();
    if (d > out.distance[v]) continue;
    for (const auto& [u, len] : adj[static_cast<std::size_t>(v)]) {
      const float nd = d + len;
      if (nd < out.distance[u]) {
        out.distance[u] = nd;
        source[static_cast<std::size_t>(u)] = source[static_cast<std::size_t>(v)];
        queue.emplace(nd, u);
      }
    }
  }

  // The difference to carry: 6 channels (xyz, rgb), known on observed vertices, copied from the nearest
  // one inside the band, then smoothed with the observed values fixed.
  const int channels = colors && data.has_colors() ? 6 : 3;
  Eigen::MatrixXf delta = Eigen::MatrixXf::Zero(channels, n);
  std::vector<Eigen::Index> band;
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Index s = source[static_cast<std::size_t>(i)];
    if (s < 0 || out.distance[i] >= width) continue;
    delta.col(i).head<3>() = data.positions.col(s) - approximation.positions.col(s);
    if (channels == 6) delta.col(i).tail<3>() = data.colors.col(s) - approximation.colors.col(s);
    if (!out.observed[i]) band.push_back(i);
  }
  Eigen::MatrixXf next = delta;
  for (int sweep = 0; sweep < options.smoothing_sweeps; ++sweep) {
    for (const Eigen::Index i : band) {
      Eigen::VectorXf sum = Eigen::VectorXf::Zero(channels);
      float wsum = 0;
      for (const auto& [u, len] : adj[static_cast<std::size_t>(i)]) {
        (void)len;
        sum += delta.col(u);  // outside the band delta is 0: the membrane fades towards the far region
        wsum += 1;
      }
      if (wsum > 0) next.col(i) = sum / wsum;
    }
    for (const Eigen::Index i : band) delta.col(i) = next.col(i);
  }

  out.mesh = approximation;
  out.mesh.valid.resize(0);
  for (Eigen::Index i = 0; i < n; ++i) {
    if (out.observed[i]) {
      out.mesh.positions.col(i) = data.positions.col(i);
      if (channels == 6) out.mesh.colors.col(i) = data.colors.col(i);
      continue;
    }
    const double x = std::clamp(static_cast<double>(out.distance[i]) / width, 0.0, 1.0);
    const float fade = static_cast<float>(1.0 - x * x * (3.0 - 2.0 * x));
    if (fade <= 0) continue;
    out.mesh.positions.col(i) += fade * delta.col(i).head<3>();
    if (channels == 6) out.mesh.colors.col(i) += fade * delta.col(i).tail<3>();
  }
  return out;
}

}  // namespace rmorph::fit
