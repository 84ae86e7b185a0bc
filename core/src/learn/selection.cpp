// Automatic subset selection for the learning loop: the paper's sec. 4, step 7, where a supervisor looks
// for correspondence artefacts in caricatures (factor 2) and anti-faces (factor −1) (Basso, Vetter,
// Blanz). The artefact measures (flipped triangles, edge-length distortion, umbrella-Laplacian roughness
// and spikes) are rmorph's stand-in for the human eye; see selection.hpp.
#include "rmorph/learn/selection.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <unordered_set>
#include <utility>
#include <vector>

#include <Eigen/Geometry>

namespace rmorph::learn {

StatusOr<ArtefactMeasures> measure_caricature(const mesh::Mesh& warped, const mesh::Mesh& mean, double factor,
                                              double spike_edges, int smooth_iterations) {
  const Eigen::Index n = mean.num_vertices();
  if (warped.num_vertices() != n) {
    return invalid_argument("selection: the warped example has " + std::to_string(warped.num_vertices()) +
                            " vertices, the mean " + std::to_string(n));
  }
  const auto found = [&](Eigen::Index v) { return warped.is_valid(v); };
  // The edges of the triangles with three found vertices (and whose mean triangle is not degenerate).
  std::vector<std::vector<Eigen::Index>> neighbours(static_cast<std::size_t>(n));
  std::vector<double> edge_sum(static_cast<std::size_t>(n), 0.0);
  std::vector<std::pair<Eigen::Index, Eigen::Index>> edge_list;
  std::vector<Eigen::Index> tri_list;
  std::unordered_set<std::uint64_t> seen;
  for (Eigen::Index t = 0; t < mean.num_triangles(); ++t) {
    const auto idx = mean.triangles.col(t);
    if (!found(idx[0]) || !found(idx[1]) || !found(idx[2])) continue;
    const Vector3d m0 = mean.positions.col(idx[0]).cast<double>(), m1 = mean.positions.col(idx[1]).cast<double>(),
                   m2 = mean.positions.col(idx[2]).cast<double>();
    if ((m1 - m0).cross(m2 - m0).squaredNorm() == 0.0) continue;  // a degenerate triangle of the mean says nothing
    tri_list.push_back(t);
    for (int k = 0; k < 3; ++k) {
      const Eigen::Index a = std::min(idx[k], idx[(k + 1) % 3]), b = std::max(idx[k], idx[(k + 1) % 3]);
      if (!seen.insert(static_cast<std::uint64_t>(a) * static_cast<std::uint64_t>(n) + static_cast<std::uint64_t>(b)).second)
        continue;
      const double lm = (mean.positions.col(a) - mean.positions.col(b)).cast<double>().norm();
      if (lm <= 0.0) continue;
      edge_list.emplace_back(a, b);
      neighbours[static_cast<std::size_t>(a)].push_back(b);
      neighbours[static_cast<std::size_t>(b)].push_back(a);
      edge_sum[static_cast<std::size_t>(a)] += lm;
      edge_sum[static_cast<std::size_t>(b)] += lm;
    }
  }
  // The displacement x − m on the found vertices, low-passed by `smooth_iterations` umbrella steps.
  Eigen::Matrix3Xd d = Eigen::Matrix3Xd::Zero(3, n);
  for (Eigen::Index v = 0; v < n; ++v)
    if (found(v)) d.col(v) = (warped.positions.col(v) - mean.positions.col(v)).cast<double>();
  for (int it = 0; it < smooth_iterations; ++it) {
    Eigen::Matrix3Xd next = d;
    for (Eigen::Index v = 0; v < n; ++v) {
      const auto& nb = neighbours[static_cast<std::size_t>(v)];
      if (nb.empty()) continue;
      Vector3d avg = Vector3d::Zero();
      for (const Eigen::Index u : nb) avg += d.col(u);
      next.col(v) = 0.5 * d.col(v) + 0.5 * avg / static_cast<double>(nb.size());
    }
    d = std::move(next);
  }
  Eigen::Matrix3Xd c(3, n);
  for (Eigen::Index v = 0; v < n; ++v) c.col(v) = mean.positions.col(v).cast<double>() + factor * d.col(v);
  ArtefactMeasures out;
  Eigen::Index flipped = 0;
  for (const Eigen::Index t : tri_list) {
    const auto idx = mean.triangles.col(t);
    const Vector3d m0 = mean.positions.col(idx[0]).cast<double>(), m1 = mean.positions.col(idx[1]).cast<double>(),
                   m2 = mean.positions.col(idx[2]).cast<double>();
    const Vector3d nm = (m1 - m0).cross(m2 - m0);
    const Vector3d nc = (c.col(idx[1]) - c.col(idx[0])).cross(c.col(idx[2]) - c.col(idx[0]));
    if (nm.dot(nc) <= 0.0) ++flipped;
  }
  double log2_sum = 0.0;
  for (const auto& [a, b] : edge_list) {
    const double lm = (mean.positions.col(a) - mean.positions.col(b)).cast<double>().norm();
    const double lc = (c.col(a) - c.col(b)).norm();
    const double r = std::log(std::max(lc, 1e-6 * lm) / lm);
    log2_sum += r * r;
  }
  out.flipped = tri_list.empty() ? 0.0 : static_cast<double>(flipped) / static_cast<double>(tri_list.size());
  out.edge_rms = edge_list.empty() ? 0.0 : std::sqrt(log2_sum / static_cast<double>(edge_list.size()));
  // Umbrella Laplacian of the caricature's displacement f·d, per local edge length.
  double rough2 = 0.0;
  Eigen::Index counted = 0, spikes = 0;
  for (Eigen::Index v = 0; v < n; ++v) {
    const auto& nb = neighbours[static_cast<std::size_t>(v)];
    if (nb.empty()) continue;
    Vector3d avg = Vector3d::Zero();
    for (const Eigen::Index u : nb) avg += d.col(u);
    avg /= static_cast<double>(nb.size());
    const double h = edge_sum[static_cast<std::size_t>(v)] / static_cast<double>(nb.size());
    if (!(h > 0.0)) continue;
    const double l = std::abs(factor) * (d.col(v) - avg).norm() / h;
    rough2 += l * l;
    ++counted;
    if (l > spike_edges) ++spikes;
  }
  out.rough_rms = counted > 0 ? std::sqrt(rough2 / static_cast<double>(counted)) : 0.0;
  out.spikes = counted > 0 ? static_cast<double>(spikes) / static_cast<double>(counted) : 0.0;
  return out;
}

int smoothing_iterations(const mesh::Mesh& mean, double smooth_mm, double units_per_mm) {
  if (!(smooth_mm > 0.0) || mean.num_triangles() == 0) return 0;
  double sum = 0.0;
  for (Eigen::Index t = 0; t < mean.num_triangles(); ++t) {
    const auto idx = mean.triangles.col(t);
    for (int k = 0; k < 3; ++k) sum += (mean.positions.col(idx[k]) - mean.positions.col(idx[(k + 1) % 3])).norm();
  }
  const double h = sum / (3.0 * static_cast<double>(mean.num_triangles()));
  if (!(h > 0.0)) return 0;
  const double r = smooth_mm * units_per_mm / h;
  return static_cast<int>(std::clamp(std::lround(r * r), 0L, 50L));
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
                                       const SelectionOptions& options, double units_per_mm) {
  SelectionScore s;
  const int smooth = smoothing_iterations(mean, options.smooth_mm, units_per_mm);
  RMORPH_ASSIGN_OR_RETURN(s.caricature, measure_caricature(warped, mean, 2.0, options.spike_edges, smooth));
  RMORPH_ASSIGN_OR_RETURN(s.antiface, measure_caricature(warped, mean, -1.0, options.spike_edges, smooth));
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
