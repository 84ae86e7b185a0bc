// Non-rigid ICP with annealed stiffness, displacement-field form (Amberg, Romdhani & Vetter 2007). See
// refine.hpp for the energy and the linear system.
#include "rmorph/fit/refine.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <utility>
#include <vector>

#include <Eigen/LU>

#include "rmorph/common/threads.hpp"
#include "rmorph/mesh/scan_matcher.hpp"

namespace rmorph::fit {
namespace {

constexpr double kPi = 3.14159265358979323846;
/// μ / α: the tie of every displacement to zero, small enough that an unmatched part follows its matched
/// neighbours over ~1000 edges (√(α/μ)), large enough that a part with no match at all is well-posed.
constexpr double kTie = 1e-6;

/// The unique edges of a triangle mesh, each once as (min, max).
std::vector<std::pair<int, int>> unique_edges(const Matrix3Xi& triangles) {
  std::vector<std::pair<int, int>> edges;
  edges.reserve(static_cast<std::size_t>(triangles.cols()) * 3);
  for (Eigen::Index t = 0; t < triangles.cols(); ++t) {
    for (int j = 0; j < 3; ++j) {
      const int a = triangles(j, t), b = triangles((j + 1) % 3, t);
      if (a != b) edges.emplace_back(std::min(a, b), std::max(a, b));
    }
  }
  std::sort(edges.begin(), edges.end());
  edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
  return edges;
}

/// Matches of the vertices of `deformed` (its own vertex normals) on the scan, in parallel; only those
/// `pulled` marks valid are queried (the others stay unmatched: they have no data term).
std::vector<mesh::ScanMatch> match_all(const mesh::ScanMatcher& matcher, const mesh::Mesh& deformed,
                                       const mesh::Mesh& pulled, double gate, double min_cos, int threads) {
  const Matrix3Xf normals = mesh::vertex_normals(deformed);
  const Eigen::Index n = deformed.num_vertices();
  std::vector<mesh::ScanMatch> out(static_cast<std::size_t>(n));
  constexpr Eigen::Index kChunk = 2048;
  const int chunks = static_cast<int>((n + kChunk - 1) / kChunk);
  parallel_for(chunks, thread_count(threads), [&](int c) {
    const Eigen::Index end = std::min(n, (c + 1) * kChunk);
    for (Eigen::Index i = c * kChunk; i < end; ++i) {
      if (!pulled.is_valid(i)) continue;
      const Vector3d nrm = normals.col(i).cast<double>();
      if (nrm.squaredNorm() < 0.5) continue;  // a vertex of no triangle: no normal, no match
      out[static_cast<std::size_t>(i)] = matcher.match(deformed.positions.col(i).cast<double>(), nrm, gate, min_cos);
    }
  });
  return out;
}

/// The mesh's adjacency in compressed rows: the neighbours of vertex i are nbr[start[i], start[i + 1]).
struct Adjacency {
  std::vector<int> start, nbr;
};

Adjacency adjacency(Eigen::Index n, const std::vector<std::pair<int, int>>& edges) {
  Adjacency g;
  g.start.assign(static_cast<std::size_t>(n) + 1, 0);
  for (const auto& [a, b] : edges) {
    ++g.start[static_cast<std::size_t>(a) + 1];
    ++g.start[static_cast<std::size_t>(b) + 1];
  }
  for (std::size_t i = 1; i < g.start.size(); ++i) g.start[i] += g.start[i - 1];
  g.nbr.resize(static_cast<std::size_t>(g.start.back()));
  std::vector<int> fill(g.start.begin(), g.start.end() - 1);
  for (const auto& [a, b] : edges) {
    g.nbr[static_cast<std::size_t>(fill[static_cast<std::size_t>(a)]++)] = b;
    g.nbr[static_cast<std::size_t>(fill[static_cast<std::size_t>(b)]++)] = a;
  }
  return g;
}

/// Preconditioned conjugate gradients for (B + αL + μI) D = R, D and R 3 × n (a column per vertex), B one
/// symmetric 3 × 3 block per vertex, L the graph Laplacian of `g`; the preconditioner is the inverse of
/// each vertex's 3 × 3 diagonal block B_i + (α deg_i + μ) I. Warm-started from *d. Returns the iterations.
/// Each pass runs over fixed chunks of vertices on `threads` workers and sums the chunks' partial dot
/// products in chunk order, so the result does not depend on the thread count.
StatusOr<int> solve_blocks(const std::vector<Eigen::Matrix3d>& blocks, const Adjacency& g, double alpha, double tie,
                           const Eigen::Matrix3Xd& rhs, const RefineOptions& options, Eigen::Matrix3Xd* d) {
  const Eigen::Index n = rhs.cols();
  constexpr Eigen::Index kChunk = 4096;
  const int chunks = static_cast<int>((n + kChunk - 1) / kChunk);
  const int workers = thread_count(options.threads);
  std::vector<double> part(static_cast<std::size_t>(chunks)), part2(static_cast<std::size_t>(chunks));
  // fn(begin, end, chunk) over every chunk; then the sum of part (and part2) in chunk order.
  const auto over_chunks = [&](const auto& fn) {
    parallel_for(chunks, workers, [&](int c) {
      const Eigen::Index begin = c * kChunk, end = std::min(n, begin + kChunk);
      fn(begin, end, static_cast<std::size_t>(c));
    });
  };
  const auto sum = [&](const std::vector<double>& v) {
    double total = 0.0;
    for (const double x : v) total += x;
    return total;
  };
  std::vector<Eigen::Matrix3d> inv(static_cast<std::size_t>(n));
  std::vector<double> diag(static_cast<std::size_t>(n));
  over_chunks([&](Eigen::Index begin, Eigen::Index end, std::size_t) {
    for (Eigen::Index i = begin; i < end; ++i) {
      const std::size_t k = static_cast<std::size_t>(i);
      diag[k] = alpha * (g.start[k + 1] - g.start[k]) + tie;
      inv[k] = (blocks[k] + diag[k] * Eigen::Matrix3d::Identity()).inverse();
    }
  });
  // y = A x on [begin, end); returns Σ xᵢ·yᵢ there.
  const auto apply = [&](const Eigen::Matrix3Xd& x, Eigen::Matrix3Xd& y, Eigen::Index begin, Eigen::Index end) {
    double dot = 0.0;
    for (Eigen::Index i = begin; i < end; ++i) {
      const std::size_t k = static_cast<std::size_t>(i);
      Vector3d nb = Vector3d::Zero();
      for (int e = g.start[k]; e < g.start[k + 1]; ++e) nb += x.col(g.nbr[static_cast<std::size_t>(e)]);
      y.col(i) = blocks[k] * x.col(i) + diag[k] * x.col(i) - alpha * nb;
      dot += x.col(i).dot(y.col(i));
    }
    return dot;
  };
  const double rhs_norm2 = rhs.squaredNorm();
  if (rhs_norm2 == 0.0) {
    d->setZero();
    return 0;
  }
  const double stop2 = options.cg_tolerance * options.cg_tolerance * rhs_norm2;
  Eigen::Matrix3Xd r(3, n), z(3, n), p(3, n), ap(3, n);
  // r = R − A d, z = P r, p = z; part = r·z, part2 = r·r.
  over_chunks([&](Eigen::Index begin, Eigen::Index end, std::size_t c) {
    apply(*d, ap, begin, end);
    double rz = 0.0, rr = 0.0;
    for (Eigen::Index i = begin; i < end; ++i) {
      r.col(i) = rhs.col(i) - ap.col(i);
      z.col(i) = inv[static_cast<std::size_t>(i)] * r.col(i);
      p.col(i) = z.col(i);
      rz += r.col(i).dot(z.col(i));
      rr += r.col(i).squaredNorm();
    }
    part[c] = rz;
    part2[c] = rr;
  });
  double rz = sum(part), rr = sum(part2);
  int it = 0;
  for (; it < options.cg_max_iterations && rr > stop2; ++it) {
    over_chunks([&](Eigen::Index begin, Eigen::Index end, std::size_t c) { part[c] = apply(p, ap, begin, end); });
    const double pap = sum(part);
    if (!(pap > 0)) return internal_error("refine: the linear system is not positive definite");
    const double step = rz / pap;
    over_chunks([&](Eigen::Index begin, Eigen::Index end, std::size_t c) {
      double rz_c = 0.0, rr_c = 0.0;
      for (Eigen::Index i = begin; i < end; ++i) {
        d->col(i) += step * p.col(i);
        r.col(i) -= step * ap.col(i);
        z.col(i) = inv[static_cast<std::size_t>(i)] * r.col(i);
        rz_c += r.col(i).dot(z.col(i));
        rr_c += r.col(i).squaredNorm();
      }
      part[c] = rz_c;
      part2[c] = rr_c;
    });
    const double rz_next = sum(part);
    rr = sum(part2);
    const double beta = rz_next / rz;
    over_chunks([&](Eigen::Index begin, Eigen::Index end, std::size_t) {
      for (Eigen::Index i = begin; i < end; ++i) p.col(i) = z.col(i) + beta * p.col(i);
    });
    rz = rz_next;
  }
  if (!d->allFinite()) return internal_error("refine: the linear solve diverged");
  return it;
}

}  // namespace

Status validate(const RefineOptions& o) {
  const auto bad = [](const std::string& what) { return invalid_argument("refine options: " + what); };
  if (o.smoothing_mm.empty()) return bad("smoothing_mm must name at least one stage");
  for (const double l : o.smoothing_mm) {
    if (!(l > 0) || !std::isfinite(l)) return bad("every smoothing length must be finite and > 0 mm");
  }
  if (o.iterations < 1) return bad("iterations must be at least 1");
  if (!(o.gate_mm > 0) || !std::isfinite(o.gate_mm)) return bad("gate_mm must be finite and > 0");
  if (!(o.gate_last_mm > 0) || o.gate_last_mm > o.gate_mm) return bad("gate_last_mm must be in (0, gate_mm]");
  if (!(o.max_normal_angle_deg > 0 && o.max_normal_angle_deg <= 180)) return bad("max_normal_angle_deg must be in (0, 180]");
  if (o.cg_max_iterations < 1) return bad("cg_max_iterations must be at least 1");
  if (!(o.cg_tolerance > 0 && o.cg_tolerance < 1)) return bad("cg_tolerance must be in (0, 1)");
  if (!(o.point_to_plane >= 0 && o.point_to_plane <= 1)) return bad("point_to_plane must be in [0, 1]");
  return ok_status();
}

StatusOr<Refinement> refine(const mesh::Mesh& approximation, const mesh::Mesh& scan, double meters_per_unit,
                            const RefineOptions& options, const std::string& scan_name, ProgressSink* progress,
                            const CancelToken* cancel) {
  RMORPH_RETURN_IF_ERROR(validate(options));
  const auto t0 = std::chrono::steady_clock::now();
  if (!(meters_per_unit > 0) || !std::isfinite(meters_per_unit)) return invalid_argument("refine: meters_per_unit must be > 0");
  const Eigen::Index n = approximation.num_vertices();
  if (n == 0 || approximation.num_triangles() == 0) return invalid_argument("refine: the approximation has no triangles");
  if (!approximation.positions.allFinite()) return invalid_argument("refine: the approximation's positions must be finite");
  if (approximation.has_mask() && approximation.num_valid() == 0) {
    return invalid_argument("refine: no vertex of the approximation may be pulled (its valid mask is all 0)");
  }
  auto built = mesh::ScanMatcher::build(scan);
  if (!built.ok()) return invalid_argument(scan_name + ": " + built.status().message());
  mesh::ScanMatcher& matcher = *built;
  matcher.set_normal_sign(options.scan_inside_out ? -1.0 : 1.0);

  const double mm = 0.001 / meters_per_unit;  // one millimetre in the meshes' unit
  const double min_cos = std::cos(options.max_normal_angle_deg * kPi / 180.0);
  const auto edges = unique_edges(approximation.triangles);
  double edge_sum = 0.0;
  for (const auto& [a, b] : edges) edge_sum += (approximation.positions.col(a) - approximation.positions.col(b)).cast<double>().norm();
  const double mean_edge = edge_sum / static_cast<double>(std::max<std::size_t>(edges.size(), 1));
  if (!(mean_edge > 0)) return invalid_argument("refine: the approximation's edges have zero length");
  const Adjacency graph = adjacency(n, edges);

  // V (3 × n, a column per vertex, mesh unit) and the unknown displacements D; the deformed mesh is V + D.
  const Eigen::Matrix3Xd v = approximation.positions.cast<double>();
  Eigen::Matrix3Xd d = Eigen::Matrix3Xd::Zero(3, n);
  Refinement out;
  out.deformed = approximation;
  out.deformed.valid.resize(0);  // every vertex valid; the approximation's colours stay

  const int stages = static_cast<int>(options.smoothing_mm.size());
  const int total = stages * options.iterations;
  // The gate of stage s: geometric from gate_mm to gate_last_mm (mesh unit).
  const auto gate_of_stage = [&](int s) {
    const double t = stages > 1 ? static_cast<double>(s) / (stages - 1) : 1.0;
    return options.gate_mm * std::pow(options.gate_last_mm / options.gate_mm, t) * mm;
  };
  for (int s = 0; s < stages; ++s) {
    const double ell = options.smoothing_mm[static_cast<std::size_t>(s)] * mm;
    const double alpha = (ell / mean_edge) * (ell / mean_edge);
    for (int it = 0; it < options.iterations; ++it) {
      if (is_cancelled(cancel)) return cancelled("refine cancelled");
      const int done = s * options.iterations + it;
      char msg[96];
      std::snprintf(msg, sizeof msg, "stiffness %.3g mm, iteration %d", options.smoothing_mm[static_cast<std::size_t>(s)], it + 1);
      report_progress(progress, "refine", static_cast<double>(done) / total, msg);
      RefineStepReport rep;
      rep.stage = s;
      rep.iteration = it;
      rep.smoothing_mm = options.smoothing_mm[static_cast<std::size_t>(s)];
      const double gate = gate_of_stage(s);
      rep.gate_mm = gate / mm;
      out.deformed.positions = (v + d).cast<float>();
      const std::vector<mesh::ScanMatch> matches = match_all(matcher, out.deformed, approximation, gate, min_cos, options.threads);

      // The system (WB + αL + μI) D = WB (C − V), B_i the 3 × 3 block of refine.hpp (zero where w_i = 0).
      std::vector<Eigen::Matrix3d> blocks(static_cast<std::size_t>(n), Eigen::Matrix3d::Zero());
      Eigen::Matrix3Xd rhs = Eigen::Matrix3Xd::Zero(3, n);
      Eigen::Index matched = 0;
      double sum2 = 0.0;
      const double lambda = options.point_to_plane;
      for (Eigen::Index i = 0; i < n; ++i) {
        const mesh::ScanMatch& m = matches[static_cast<std::size_t>(i)];
        if (!m.ok || !approximation.is_valid(i)) continue;
        Eigen::Matrix3d& bi = blocks[static_cast<std::size_t>(i)];
        bi = (1.0 - lambda) * Eigen::Matrix3d::Identity() + lambda * m.normal * m.normal.transpose();
        rhs.col(i) = bi * (m.point - v.col(i));
        ++matched;
        sum2 += m.distance * m.distance;
      }
      rep.matched = static_cast<int>(matched);
      if (matched == 0) {
        if (done == 0) {
          return invalid_data(scan_name + ": refine: no vertex of the fitted approximation matches the scan "
                              "(the fit is probably wrong)");
        }
        break;  // nothing left to pull: keep the current field
      }
      rep.rms_mm = std::sqrt(sum2 / static_cast<double>(matched)) / mm;
      RMORPH_ASSIGN_OR_RETURN(rep.cg_iterations,
                              solve_blocks(blocks, graph, alpha, kTie * alpha, rhs, options, &d));
      out.steps.push_back(rep);
    }
  }

  // The correspondence: the final deformed vertices matched on the scan with the last gate.
  out.deformed.positions = (v + d).cast<float>();
  const double gate = options.gate_last_mm * mm;
  const std::vector<mesh::ScanMatch> matches = match_all(matcher, out.deformed, approximation, gate, min_cos, options.threads);
  out.warped.positions = out.deformed.positions;  // placeholders where missing
  out.warped.triangles = approximation.triangles;
  out.warped.valid = MaskX::Zero(n);
  const bool colors = scan.has_colors() || scan.has_texture();
  if (colors) out.warped.colors = Matrix3Xf::Zero(3, n);
  Eigen::Index found = 0;
  double sum2 = 0.0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const mesh::ScanMatch& m = matches[static_cast<std::size_t>(i)];
    if (!m.ok || !approximation.is_valid(i)) continue;
    out.warped.positions.col(i) = m.point.cast<float>();
    if (colors) out.warped.colors.col(i) = m.color.cast<float>();
    out.warped.valid[i] = 1;
    sum2 += m.distance * m.distance;
    ++found;
  }
  out.found_fraction = static_cast<double>(found) / static_cast<double>(n);
  out.rms_mm = found > 0 ? std::sqrt(sum2 / static_cast<double>(found)) / mm : 0.0;
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  report_progress(progress, "refine", 1.0, "refined");
  return out;
}

}  // namespace rmorph::fit
