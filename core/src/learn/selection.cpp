// Automatic subset selection for the learning loop: the paper's sec. 4, step 7, where a supervisor looks
// for correspondence artefacts in caricatures (factor 2) and anti-faces (factor −1) (Basso, Vetter,
// Blanz). The artefact measures (flipped triangles, edge-length distortion, umbrella-Laplacian roughness
// and spikes) are rmorph's stand-in for the human eye; see selection.hpp.
#include "rmorph/learn/selection.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <unordered_set>
#include <vector>

#include <Eigen/Geometry>

namespace rmorph::learn {

StatusOr<ArtefactMeasures> measure_caricature(const mesh::Mesh& warped, const mesh::Mesh& mean, double factor,
                                              double spike_edges) {
  const Eigen::Index n = mean.num_vertices();
  if (warped.num_vertices() != n) {
    return invalid_argument("selection: the warped example has " + std::to_string(warped.num_vertices()) +
                            " vertices, the mean " + std::to_string(n));
  }
  const auto found = [&](Eigen::Index v) { return warped.is_valid(v); };
  Eigen::Matrix3Xd c(3, n);
  for (Eigen::Index v = 0; v < n; ++v) {
    const Vector3d m = mean.positions.col(v).cast<double>();
    c.col(v) = found(v) ? Vector3d(m + factor * (warped.positions.col(v).cast<double>() - m)) : m;
  }
  ArtefactMeasures out;
  // Triangles with three found vertices: flips and edges.
  std::vector<std::vector<Eigen::Index>> neighbours(static_cast<std::size_t>(n));
  std::vector<double> edge_sum(static_cast<std::size_t>(n), 0.0);
  std::vector<int> edge_count(static_cast<std::size_t>(n), 0);
  std::unordered_set<std::uint64_t> seen;
  Eigen::Index triangles = 0, flipped = 0;
  double log2_sum = 0.0;
  Eigen::Index edges = 0;
  for (Eigen::Index t = 0; t < mean.num_triangles(); ++t) {
    const auto idx = mean.triangles.col(t);
    if (!found(idx[0]) || !found(idx[1]) || !found(idx[2])) continue;
    const Vector3d m0 = mean.positions.col(idx[0]).cast<double>(), m1 = mean.positions.col(idx[1]).cast<double>(),
                   m2 = mean.positions.col(idx[2]).cast<double>();
    const Vector3d nm = (m1 - m0).cross(m2 - m0);
    const Vector3d nc = (c.col(idx[1]) - c.col(idx[0])).cross(c.col(idx[2]) - c.col(idx[0]));
    if (nm.squaredNorm() == 0.0) continue;  // a degenerate triangle of the mean says nothing
    ++triangles;
    if (nm.dot(nc) <= 0.0) ++flipped;
    for (int j = 0; j < 3; ++j) {
      const Eigen::Index a = std::min(idx[j], idx[(j + 1) % 3]), b = std::max(idx[j], idx[(j + 1) % 3]);
      if (!seen.insert(static_cast<std::uint64_t>(a) * static_cast<std::uint64_t>(n) + static_cast<std::uint64_t>(b)).second)
        continue;
      const double lm = (mean.positions.col(a) - mean.positions.col(b)).cast<double>().norm();
      const double lc = (c.col(a) - c.col(b)).norm();
      if (lm <= 0.0) continue;
      const double r = std::log(std::max(lc, 1e-6 * lm) / lm);
      log2_sum += r * r;
      ++edges;
      neighbours[static_cast<std::size_t>(a)].push_back(b);
      neighbours[static_cast<std::size_t>(b)].push_back(a);
      edge_sum[static_cast<std::size_t>(a)] += lm;
      edge_sum[static_cast<std::size_t>(b)] += lm;
      ++edge_count[static_cast<std::size_t>(a)];
      ++edge_count[static_cast<std::size_t>(b)];
    }
  }
  out.flipped = triangles > 0 ? static_cast<double>(flipped) / static_cast<double>(triangles) : 0.0;
  out.edge_rms = edges > 0 ? std::sqrt(log2_sum / static_cast<double>(edges)) : 0.0;
  // Umbrella Laplacian of the displacement over the found vertices with found neighbours.
  double rough2 = 0.0;
  Eigen::Index counted = 0, spikes = 0;
  for (Eigen::Index v = 0; v < n; ++v) {
    const auto& nb = neighbours[static_cast<std::size_t>(v)];
    if (nb.empty()) continue;
    const Vector3d dv = c.col(v) - mean.positions.col(v).cast<double>();
    Vector3d avg = Vector3d::Zero();
    for (const Eigen::Index u : nb) avg += c.col(u) - mean.positions.col(u).cast<double>();
    avg /= static_cast<double>(nb.size());
    const double h = edge_sum[static_cast<std::size_t>(v)] / edge_count[static_cast<std::size_t>(v)];
    if (!(h > 0.0)) continue;
    const double l = (dv - avg).norm() / h;
    rough2 += l * l;
    ++counted;
    if (l > spike_edges) ++spikes;
  }
  out.rough_rms = counted > 0 ? std::sqrt(rough2 / static_cast<double>(counted)) : 0.0;
  out.spikes = counted > 0 ? static_cast<double>(spikes) / static_cast<double>(counted) : 0.0;
  return out;
}

namespace {

std::string percent(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.2g %%", 100.0 * x);
  return buf;
}

std::string number(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3g", x);
  return buf;
}

}  // namespace

StatusOr<SelectionScore> score_example(const mesh::Mesh& warped, const mesh::Mesh& mean,
                                       const SelectionOptions& options) {
  SelectionScore s;
  RMORPH_ASSIGN_OR_RETURN(s.caricature, measure_caricature(warped, mean, 2.0, options.spike_edges));
  RMORPH_ASSIGN_OR_RETURN(s.antiface, measure_caricature(warped, mean, -1.0, options.spike_edges));
  s.found = warped.has_mask() ? static_cast<double>(warped.num_valid()) / static_cast<double>(warped.num_vertices()) : 1.0;
  std::string reasons;
  const double t = options.threshold;
  const auto add = [&](const char* what, double ratio, const std::string& text) {
    s.score = std::max(s.score, ratio);
    if (ratio > t) reasons += (reasons.empty() ? "" : "; ") + std::string(what) + ": " + text;
  };
  for (int f = 0; f < 2; ++f) {
    const ArtefactMeasures& m = f == 0 ? s.caricature : s.antiface;
    const char* what = f == 0 ? "caricature" : "anti-face";
    add(what, m.flipped / options.max_flipped,
        percent(m.flipped) + " flipped triangles (limit " + percent(t * options.max_flipped) + ")");
    add(what, m.edge_rms / options.max_edge_rms,
        "edge-length distortion " + number(m.edge_rms) + " (limit " + number(t * options.max_edge_rms) + ")");
    add(what, m.rough_rms / options.max_rough_rms,
        "roughness " + number(m.rough_rms) + " (limit " + number(t * options.max_rough_rms) + ")");
    add(what, m.spikes / options.max_spikes,
        percent(m.spikes) + " spikes (limit " + percent(t * options.max_spikes) + ")");
  }
  add("found", s.found > 0 ? options.min_found / s.found : 1e9,
      percent(s.found) + " of the vertices (at least " + percent(options.min_found / t) + ")");
  s.reasons = reasons;
  return s;
}

}  // namespace rmorph::learn
