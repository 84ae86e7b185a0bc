// A face-only scan cut from a generated one, for the tests of core/align and core/fit: the scan's own
// vertices and triangles within a ball about the nose tip, as 3D face recognition crops a head scan
// (FRGC: 100 mm about the nose tip), optionally rescaled into no standard unit.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "rmorph/mesh/mesh.hpp"
#include "rmorph/mesh/submesh.hpp"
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
  std::vector<std::uint8_t> keep(static_cast<std::size_t>(m.num_vertices()));
  for (Eigen::Index i = 0; i < m.num_vertices(); ++i)
    keep[static_cast<std::size_t>(i)] = (m.positions.col(i).cast<double>() - nose).norm() <= radius;
  mesh::Mesh crop = *mesh::keep_vertices(m, keep);  // keep has the mesh's size
  crop.positions *= static_cast<float>(factor);
  crop.colors.resize(3, 0);
  return crop;
}

}  // namespace rmorph::test
