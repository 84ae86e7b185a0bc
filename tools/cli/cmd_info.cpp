// rmorph info MODEL.glb [--json]: a model's size and statistics (DESIGN.md §6 lists the JSON keys).
#include <cstdio>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "commands.hpp"
#include "rmorph/io/model_file.hpp"
#include "rmorph/model/linear_model.hpp"

namespace rmorph::cli {

namespace {

int run_info(const std::string& path, bool json) {
  auto model = io::read_model(path);
  if (!model.ok()) return fail(model.status());
  const auto& m = *model;
  const double df_s = model::degrees_of_freedom(m.shape, m.shape.sigma2);
  const double df_t = model::degrees_of_freedom(m.texture, m.texture.sigma2);
  if (json) {
    nlohmann::json j;
    j["file"] = path;
    j["version"] = io::kModelFileVersion;
    j["vertices"] = m.num_vertices();
    j["triangles"] = m.triangles.cols();
    j["examples"] = m.num_examples;
    j["unit"] = m.unit;
    j["generator"] = m.generator;
    j["shape_components"] = m.shape.components();
    j["texture_components"] = m.texture.components();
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
  return 0;
}

}  // namespace

void add_info(CLI::App& app, Commands& commands) {
  auto path = std::make_shared<std::string>();
  auto json = std::make_shared<bool>(false);
  CLI::App* sub = app.add_subcommand("info", "Print a model's size and statistics");
  sub->add_option("MODEL", *path, "model file (.glb)")->required();
  sub->add_flag("--json", *json, "machine-readable output");
  commands.push_back({sub, [path, json] { return run_info(*path, *json); }});
}

}  // namespace rmorph::cli
