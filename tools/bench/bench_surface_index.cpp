// Benchmark of closest-point queries (mesh::SurfaceIndex: alignment, fitting and evaluation spend most
// of their time in them). `rmorph_bench_surface_index [MESH...] [--reps N]`; without a mesh, a generated
// face of 20,000 triangles.
//
// Queries as ICP and fitting make them: from points on the surface (the centres of triangles drawn
// uniformly), moved along a random direction by 0.1, 1, 5 and 20 mean edge lengths; searched without a
// radius and within 17 mean edges (the alignment's first gate on a face). Reported per offset and radius,
// medians over the repetitions: the index's time per query, and as a ratio against a baseline run in the
// same process, trying every triangle (on the first 200 queries). The answers of both are compared: a
// distance that differs fails the program. The index's build time is reported too. A plain timing program.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <string>
#include <vector>

#include "bench_util.hpp"
#include "rmorph/io/mesh_io.hpp"
#include "rmorph/mesh/surface_index.hpp"
#include "rmorph/synth/simple_face.hpp"

using namespace rmorph;
using bench::Clock;
using bench::median;
using bench::since;

namespace {

// The closest distance by trying every usable triangle (three observed, finite corners); +inf when none is
// within max_distance.
double brute(const mesh::Mesh& m, const Vector3d& p, double max_distance) {
  double best = std::numeric_limits<double>::infinity();
  for (Eigen::Index t = 0; t < m.num_triangles(); ++t) {
    const auto c = m.triangles.col(t);
    bool ok = true;
    for (int k = 0; k < 3; ++k) ok = ok && m.is_valid(c[k]) && m.positions.col(c[k]).allFinite();
    if (!ok) continue;
    const Vector3d q = mesh::closest_point_on_triangle(p, m.positions.col(c[0]).cast<double>(),
                                                       m.positions.col(c[1]).cast<double>(), m.positions.col(c[2]).cast<double>());
    best = std::min(best, (q - p).norm());
  }
  return best <= max_distance ? best : std::numeric_limits<double>::infinity();
}

int run(const std::string& name, const mesh::Mesh& m, int reps) {
  double edge = 0.0;
  std::vector<Eigen::Index> usable;
  for (Eigen::Index t = 0; t < m.num_triangles(); ++t) {
    const auto c = m.triangles.col(t);
    bool ok = true;
    for (int k = 0; k < 3; ++k) ok = ok && c[k] >= 0 && c[k] < m.num_vertices() && m.is_valid(c[k]) && m.positions.col(c[k]).allFinite();
    if (!ok) continue;
    usable.push_back(t);
    edge += (m.positions.col(c[0]) - m.positions.col(c[1])).cast<double>().norm();
  }
  if (usable.empty()) {
    std::printf("%s: no usable triangle\n", name.c_str());
    return 1;
  }
  edge /= static_cast<double>(usable.size());
  std::vector<double> build_s;
  for (int r = 0; r < reps; ++r) {
    const auto t = Clock::now();
    const auto index = mesh::SurfaceIndex::build(m);
    build_s.push_back(since(t));
    if (!index.ok()) return 1;
  }
  const auto index = mesh::SurfaceIndex::build(m);
  std::printf("%s: %zu triangles, mean edge %.4g; build median %.3f s\n", name.c_str(), usable.size(), edge,
              median(build_s));
  std::printf("  %-8s %-8s %12s %14s %8s\n", "offset", "radius", "index us/q", "brute us/q", "ratio");
  synth::Rng rng(1);
  constexpr int kQueries = 20000, kBrute = 200;
  for (const double offset : {0.1, 1.0, 5.0, 20.0}) {
    std::vector<Vector3d> q(kQueries);
    for (Vector3d& p : q) {
      const auto c = m.triangles.col(usable[static_cast<std::size_t>(rng.uniform() * static_cast<double>(usable.size())) % usable.size()]);
      Vector3d dir(rng.gaussian(), rng.gaussian(), rng.gaussian());
      dir.normalize();
      p = (m.positions.col(c[0]) + m.positions.col(c[1]) + m.positions.col(c[2])).cast<double>() / 3.0 + offset * edge * dir;
    }
    for (const double radius : {std::numeric_limits<double>::infinity(), 17.0 * edge}) {
      std::vector<double> index_s, brute_s;
      double found = 0;
      for (int r = 0; r < reps; ++r) {
        auto t = Clock::now();
        for (const Vector3d& p : q) found += std::isfinite(index->closest(p, radius).distance) ? 1 : 0;
        index_s.push_back(since(t) / kQueries);
        t = Clock::now();
        for (int i = 0; i < kBrute; ++i) {
          const double b = brute(m, q[static_cast<std::size_t>(i)], radius);
          const double d = index->closest(q[static_cast<std::size_t>(i)], radius).distance;
          if (!(b == d || std::abs(b - d) <= 1e-12 * std::max(1.0, b))) {
            std::printf("query %d: the index found %.17g, brute force %.17g\n", i, d, b);
            return 1;
          }
        }
        brute_s.push_back(since(t) / kBrute);
      }
      const double a = median(index_s), b = median(brute_s);
      std::printf("  %-8.3g %-8s %12.3f %14.1f %8.4f   (%.0f %% found)\n", offset,
                  std::isinf(radius) ? "none" : "17 edges", 1e6 * a, 1e6 * b, a / b, 100.0 * found / (reps * kQueries));
    }
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  int reps = 5;
  std::vector<std::string> paths;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--reps" && i + 1 < argc) {
      reps = std::max(1, std::atoi(argv[++i]));
    } else {
      paths.push_back(a);
    }
  }
  std::printf("medians of %d runs; ratio: index / brute force per query (brute force run in the same process)\n", reps);
  int rc = 0;
  if (paths.empty()) {
    synth::SimpleFaceOptions fo;
    fo.columns = 101;
    fo.rows = 101;  // 2 × 100 × 100 = 20,000 triangles
    rc |= run("generated face", synth::random_simple_face(1, fo), reps);
  }
  for (const std::string& path : paths) {
    auto m = io::read_mesh(path);
    if (!m.ok()) {
      std::printf("%s: %s\n", path.c_str(), m.status().message().c_str());
      rc = 1;
      continue;
    }
    rc |= run(path, *m, reps);
  }
  return rc;
}
