// rmorph convert IN OUT [--draco] [--vertex-colors]: a mesh from any readable format (PLY, OBJ, STL,
// glTF/GLB) written as PLY, OBJ or GLB by OUT's extension (a texture kept in OBJ and GLB, or dropped for
// the vertex colours with --vertex-colors); an rmorph model GLB is rewritten as a model (so --draco
// compresses a model's base mesh while keeping its morph targets).
#include <cstdio>
#include <memory>
#include <string>

#include "commands.hpp"
#include "rmorph/io/file.hpp"
#include "rmorph/io/mesh_io.hpp"
#include "rmorph/io/model_file.hpp"

namespace rmorph::cli {

namespace {

int run_convert(const std::string& in, const std::string& out, bool draco, bool vertex_colors,
                const std::string& targets) {
  auto bytes = io::read_file(in);
  if (!bytes.ok()) return fail(bytes.status());
  const std::string name = io::file_name(in);
  if (io::detect_mesh_format(*bytes, name) == io::MeshFormat::kGltf) {
    auto model = io::model_from_glb(*bytes, name);
    if (model.ok()) {
      const std::string ext = out.size() >= 4 ? out.substr(out.size() - 4) : out;
      if (ext != ".glb") return fail(invalid_argument(io::file_name(out) + ": a model can only be written as .glb"));
      io::GlbWriteOptions options;
      options.draco = draco;
      options.targets = static_cast<io::TargetStorage>(target_storage(targets));
      if (const Status s = io::write_model(out, *model, options); !s.ok()) return fail(s);
      std::printf("wrote model %s\n", out.c_str());
      return 0;
    }
  }
  auto mesh = io::read_mesh(in);
  if (!mesh.ok()) return fail(mesh.status());
  if (vertex_colors) mesh->texture = nullptr;  // the colours the reader sampled per vertex stay
  if (const Status s = io::write_mesh(out, *mesh, draco); !s.ok()) return fail(s);
  std::printf("wrote %s (%lld vertices, %lld triangles)\n", out.c_str(), static_cast<long long>(mesh->num_vertices()),
              static_cast<long long>(mesh->num_triangles()));
  return 0;
}

}  // namespace

void add_convert(CLI::App& app, Commands& commands) {
  auto in = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  auto draco = std::make_shared<bool>(false);
  CLI::App* sub = app.add_subcommand("convert", "Convert a mesh (PLY, OBJ, STL, glTF/GLB) to .ply, .obj or .glb");
  sub->add_option("IN", *in, "mesh or model file")->required();
  sub->add_option("OUT", *out, "output .ply, .obj or .glb")->required();
  sub->add_flag("--draco", *draco, "compress a .glb with KHR_draco_mesh_compression");
  auto vertex_colors = std::make_shared<bool>(false);
  sub->add_flag("--vertex-colors", *vertex_colors,
                "write a textured mesh's colours per vertex instead of its texture (.obj, .glb)");
  auto targets = std::make_shared<std::string>("compact");
  add_targets_option(sub, targets.get());
  commands.push_back({sub, [in, out, draco, vertex_colors, targets] {
    return run_convert(*in, *out, *draco, *vertex_colors, *targets);
  }});
}

}  // namespace rmorph::cli
