// A face-only scan cut from a generated one, for the tests of core/align and core/fit: the scan's own
// vertices and triangles within a ball about the nose tip, as 3D face recognition crops a head scan
// (FRGC: 100 mm about the nose tip), optionally rescaled into no standard unit.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "rmorph/mesh/mesh.hpp"
#include "rmorph/synth/scan.hpp"

namespace rmorph::test {

/// The scan's vertices within `radius_fraction` × the true face's largest extent (in scan units) of the
/// true nose tip (the face's frontmost vertex, +Z out of the face, in the scan's frame), and the
/// triangles whose three corners are kept, with every coordinate multiplied by `factor` (1: the scan's
/// unit). Colours are not kept.
inline mesh::Mesh face_crop(const synth::Scan& scan, double radius_fraction, double factor = 1.0) {
  const Matrix3Xf& face = scan.face.positions;  // metres, face frame
  Eigen::Index tip = 0;
  face.row(2).maxCoeff(&tip);
  const double size = (face.rowwise().maxCoeff() - face.rowwise().minCoeff()).maxCoeff();
  const Vector3d nose =
      scan.unit_factor * (scan.scale * (scan.rotation * face.col(tip).cast<double>()) + scan.translation);
  const double radius = radius_fraction * size * scan.unit_factor * scan.scale;
  const mesh::Mesh& m = scan.mesh;
  std::vector<int> map(static_cast<std::size_t>(m.num_vertices()), -1);
  int kept = 0;
  for (Eigen::Index i = 0; i < m.num_vertices(); ++i)
    if ((m.positions.col(i).cast<double>() - nose).norm() <= radius) map[static_cast<std::size_t>(i)] = kept++;
  mesh::Mesh crop;
  crop.positions.resize(3, kept);
  for (Eigen::Index i = 0; i < m.num_vertices(); ++i)
    if (const int j = map[static_cast<std::size_t>(i)]; j >= 0) crop.positions.col(j) = m.positions.col(i) * static_cast<float>(factor);
  std::vector<Eigen::Vector3i> tris;
  for (Eigen::Index t = 0; t < m.num_triangles(); ++t) {
    const auto c = m.triangles.col(t);
    const Eigen::Vector3i k(map[static_cast<std::size_t>(c[0])], map[static_cast<std::size_t>(c[1])],
                            map[static_cast<std::size_t>(c[2])]);
    if (k.minCoeff() >= 0) tris.push_back(k);
  }
  crop.triangles.resize(3, static_cast<Eigen::Index>(tris.size()));
  for (std::size_t t = 0; t < tris.size(); ++t) crop.triangles.col(static_cast<Eigen::Index>(t)) = tris[t];
  return crop;
}

}  // namespace rmorph::test
