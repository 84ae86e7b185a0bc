// rmorph info FILE [--json]: a model's size and statistics (DESIGN.md §6 lists the JSON keys), or, for a
// mesh in any format rmorph reads (PLY, OBJ, STL, glTF/GLB that is not a model), its format, size,
// observed vertices, colours and bounds.
#include <algorithm>
#include <cstdio>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "commands.hpp"
#include "rmorph/io/file.hpp"
#include "rmorph/io/mesh_io.hpp"
#include "rmorph/io/model_file.hpp"
#include "rmorph/model/linear_model.hpp"

namespace rmorph::cli {

namespace {

int mesh_info(const std::string& path, const char* format, const mesh::Mesh& m, bool json) {
  const mesh::Bounds b = mesh::bounds(m);
  const auto vec = [](const Vector3d& v) { return nlohmann::json::array({v.x(), v.y(), v.z()}); };
  if (json) {
    nlohmann::json j;
    j["file"] = path;
    j["kind"] = "mesh";
    j["format"] = format;
    j["vertices"] = m.num_vertices();
    j["triangles"] = m.num_triangles();
    j["observed"] = m.num_valid();
    j["colors"] = m.has_colors();
    j["bounds_min"] = vec(b.lo);
    j["bounds_max"] = vec(b.hi);
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::printf("%s (%s mesh)\n", path.c_str(), format);
  std::printf("  vertices   %lld (%lld observed)\n", static_cast<long long>(m.num_vertices()),
              static_cast<long long>(m.num_valid()));
  std::printf("  triangles  %lld\n", static_cast<long long>(m.num_triangles()));
  std::printf("  colours    %s\n", m.has_colors() ? "yes" : "no");
  std::printf("  size       %.6g × %.6g × %.6g (file units)\n", b.size().x(), b.size().y(), b.size().z());
  return 0;
}

int run_info(const std::string& path, bool json) {
  auto bytes = io::read_file(path);
  if (!bytes.ok()) return fail(bytes.status());
  const std::string name = io::file_name(path);
  const io::MeshFormat format = io::detect_mesh_format(*bytes, name);
  const auto as_mesh = [&]() {
    io::MeshReadOptions options;
    options.open_related = io::open_beside(path);  // an OBJ's .mtl and texture, a glTF's .bin and images
    auto m = io::read_mesh_bytes(*bytes, name, options);
    if (!m.ok()) return fail(m.status());
    return mesh_info(path, io::mesh_format_name(format), *m, json);
  };
  if (format != io::MeshFormat::kGltf) return as_mesh();
  auto model = io::model_from_glb(*bytes, name);
  if (!model.ok()) {
    // A glTF that is not an rmorph model is described as a mesh; any other failure is the file's.
    if (model.status().message().find("not an rmorph model") != std::string::npos) return as_mesh();
    return fail(model.status());
  }
  const auto& m = *model;
  const double df_s = model::degrees_of_freedom(m.shape, m.shape.sigma2);
  const double df_t = model::degrees_of_freedom(m.texture, m.texture.sigma2);
  if (json) {
    nlohmann::json j;
    j["file"] = path;
    j["kind"] = "model";
    const auto version = io::model_file_version(*bytes, name);
    if (!version.ok()) return fail(version.status());
    j["version"] = *version;                      // the file's model format version
    j["reader_version"] = io::kModelFileVersion;  // the newest this build reads
    j["vertices"] = m.num_vertices();
    j["triangles"] = m.triangles.cols();
    j["examples"] = m.num_examples;
    j["unit"] = m.unit;
    j["generator"] = m.generator;
    j["shape_components"] = m.shape.components();
    j["texture_components"] = m.texture.components();
    j["expression_components"] = m.expression.components();
    j["landmarks"] = m.landmarks.size();
    j["sigma2_shape"] = m.shape.sigma2;
    j["sigma2_texture"] = m.texture.sigma2;
    j["df_shape"] = df_s;
    j["df_texture"] = df_t;
    j["variance_sum_shape"] = model::variance_sum(m.shape);
    j["variance_sum_texture"] = model::variance_sum(m.texture);
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::printf("%s\n", path.c_str());
  std::printf("  vertices            %lld\n", static_cast<long long>(m.num_vertices()));
  std::printf("  triangles           %lld\n", static_cast<long long>(m.triangles.cols()));
  std::printf("  examples            %d\n", m.num_examples);
  std::printf("  unit                %s\n", m.unit.c_str());
  std::printf("  generator           %s\n", m.generator.c_str());
  std::printf("  shape components    %lld   sigma2 %.6g %s^2   df %.3f   variance sum %.6g\n",
              static_cast<long long>(m.shape.components()), m.shape.sigma2, m.unit.c_str(), df_s,
              model::variance_sum(m.shape));
  std::printf("  texture components  %lld   sigma2 %.6g   df %.3f\n", static_cast<long long>(m.texture.components()),
              m.texture.sigma2, df_t);
  if (m.has_expression()) {
    std::printf("  expression components %lld   variance sum %.6g %s^2\n", static_cast<long long>(m.expression.components()),
                model::variance_sum(m.expression), m.unit.c_str());
  }
  if (!m.landmarks.empty()) std::printf("  landmarks           %zu\n", m.landmarks.size());
  return 0;
}

}  // namespace

void add_info(CLI::App& app, Commands& commands) {
  auto path = std::make_shared<std::string>();
  auto json = std::make_shared<bool>(false);
  CLI::App* sub = app.add_subcommand("info", "Print a model's size and statistics, or a mesh's (PLY, OBJ, STL, glTF/GLB)");
  sub->add_option("FILE", *path, "model (.glb) or mesh (.ply, .obj, .stl, .gltf, .glb)")->required();
  sub->add_flag("--json", *json, "machine-readable output");
  commands.push_back({sub, [path, json] { return run_info(*path, *json); }});
}

}  // namespace rmorph::cli
