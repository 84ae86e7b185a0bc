// A part of a mesh as a mesh of its own: the vertices kept and the triangles between them.
#pragma once

#include <cstdint>
#include <vector>

#include "rmorph/common/status.hpp"
#include "rmorph/mesh/mesh.hpp"

namespace rmorph::mesh {

/// The vertices i with keep[i] != 0 that are valid (Mesh::is_valid), renumbered in their order, with their
/// colours, and the triangles whose three corners are all kept, in their order and orientation, with
/// their texture coordinates and images when the mesh has a texture (the images shared, not copied). The result
/// has no mask (every vertex it holds is observed). `keep`: n flags. Errors: kInvalidArgument when `keep`
/// has another size than the mesh's vertex count.
StatusOr<Mesh> keep_vertices(const Mesh& mesh, const std::vector<std::uint8_t>& keep);

}  // namespace rmorph::mesh
