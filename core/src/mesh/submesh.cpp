#include "rmorph/mesh/submesh.hpp"

#include <string>

namespace rmorph::mesh {

StatusOr<Mesh> keep_vertices(const Mesh& mesh, const std::vector<std::uint8_t>& keep) {
  const Eigen::Index n = mesh.num_vertices();
  if (static_cast<Eigen::Index>(keep.size()) != n) {
    return invalid_argument("keep vertices: " + std::to_string(keep.size()) + " flags for " + std::to_string(n) +
                            " vertices");
  }
  std::vector<int> map(static_cast<std::size_t>(n), -1);  // old vertex → new, −1 when dropped
  int kept = 0;
  for (Eigen::Index i = 0; i < n; ++i)
    if (keep[static_cast<std::size_t>(i)] != 0 && mesh.is_valid(i)) map[static_cast<std::size_t>(i)] = kept++;
  Mesh out;
  out.positions.resize(3, kept);
  if (mesh.has_colors()) out.colors.resize(3, kept);
  for (Eigen::Index i = 0; i < n; ++i) {
    const int j = map[static_cast<std::size_t>(i)];
    if (j < 0) continue;
    out.positions.col(j) = mesh.positions.col(i);
    if (mesh.has_colors()) out.colors.col(j) = mesh.colors.col(i);
  }
  const auto mapped = [&](Eigen::Index t, int k) {
    const int v = mesh.triangles(k, t);
    return v >= 0 && v < n ? map[static_cast<std::size_t>(v)] : -1;
  };
  Eigen::Index count = 0;
  for (Eigen::Index t = 0; t < mesh.num_triangles(); ++t)
    count += mapped(t, 0) >= 0 && mapped(t, 1) >= 0 && mapped(t, 2) >= 0;
  out.triangles.resize(3, count);
  std::shared_ptr<SurfaceTexture> texture;
  if (mesh.has_texture()) {  // the kept triangles' corner coordinates and images, the same images
    texture = std::make_shared<SurfaceTexture>();
    texture->images = mesh.texture->images;
    texture->uv.resize(2, 3 * count);
    texture->image.resize(count);
  }
  count = 0;
  for (Eigen::Index t = 0; t < mesh.num_triangles(); ++t) {
    const Eigen::Vector3i c(mapped(t, 0), mapped(t, 1), mapped(t, 2));
    if (c.minCoeff() < 0) continue;
    if (texture) {
      texture->uv.middleCols<3>(3 * count) = mesh.texture->uv.middleCols<3>(3 * t);
      texture->image[count] = mesh.texture->image[t];
    }
    out.triangles.col(count++) = c;
  }
  out.texture = std::move(texture);
  return out;
}

}  // namespace rmorph::mesh
