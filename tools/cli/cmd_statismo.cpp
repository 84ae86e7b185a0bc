// rmorph import MODEL.h5 --out MODEL.glb [--unit mm]: a statismo / Basel Face Model HDF5 file as an rmorph
// model (rmorph/io/statismo.hpp says what is read and how it maps).
// rmorph export --model MODEL.glb --out OUT.h5|OUT.glb [--draco]: the model as statismo 0.9 (shape; colour
// and expression when present; σ² as noiseVariance; landmarks) or rewritten as a model GLB.
#include <cstdio>
#include <memory>
#include <string>

#include "commands.hpp"
#include "rmorph/io/file.hpp"
#include "rmorph/io/model_file.hpp"
#include "rmorph/io/statismo.hpp"
#include "rmorph/model/linear_model.hpp"

namespace rmorph::cli {

namespace {

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

void print_summary(const char* verb, const std::string& out, const model::MorphableModel& m) {
  std::printf("%s %s: %lld vertices, %lld shape, %lld colour, %lld expression components, %zu landmarks, "
              "sigma2 %.6g %s^2 (df %.3f)\n",
              verb, out.c_str(), static_cast<long long>(m.num_vertices()),
              static_cast<long long>(m.shape.components()), static_cast<long long>(m.texture.components()),
              static_cast<long long>(m.expression.components()), m.landmarks.size(), m.shape.sigma2, m.unit.c_str(),
              model::degrees_of_freedom(m.shape, m.shape.sigma2));
}

int run_import(const std::string& in, const std::string& out, const std::string& unit, const std::string& targets) {
  if (!ends_with(out, ".glb")) return fail(invalid_argument(io::file_name(out) + ": the model is written as .glb"));
  io::StatismoOptions options;
  options.unit = unit;
  auto model = io::read_statismo(in, options);
  if (!model.ok()) return fail(model.status());
  io::GlbWriteOptions glb;
  glb.targets = static_cast<io::TargetStorage>(target_storage(targets));
  if (const Status s = io::write_model(out, *model, glb); !s.ok()) return fail(s);
  print_summary("wrote model", out, *model);
  return 0;
}

int run_export(const std::string& in, const std::string& out, bool draco, const std::string& targets) {
  auto model = io::read_model(in);
  if (!model.ok()) return fail(model.status());
  if (ends_with(out, ".h5")) {
    if (draco) return fail(invalid_argument("--draco applies to .glb output only"));
    if (const Status s = io::write_statismo(out, *model); !s.ok()) return fail(s);
    print_summary("wrote statismo 0.9", out, *model);
    return 0;
  }
  if (ends_with(out, ".glb")) {
    io::GlbWriteOptions options;
    options.draco = draco;
    options.targets = static_cast<io::TargetStorage>(target_storage(targets));
    if (const Status s = io::write_model(out, *model, options); !s.ok()) return fail(s);
    print_summary("wrote model", out, *model);
    return 0;
  }
  return fail(invalid_argument(io::file_name(out) + ": a model is exported as .h5 (statismo) or .glb"));
}

}  // namespace

void add_import(CLI::App& app, Commands& commands) {
  auto in = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  auto unit = std::make_shared<std::string>();
  CLI::App* sub = app.add_subcommand("import", "Convert a statismo / Basel Face Model .h5 file to an rmorph model .glb");
  sub->add_option("MODEL", *in, "statismo HDF5 model (.h5)")->required();
  sub->add_option("--out", *out, "output model (.glb)")->required();
  sub->add_option("--unit", *unit, "the file's length unit (default: the one rmorph's export wrote, else mm, the "
                                   "Basel Face Model's: statismo stores none)")
      ->check(CLI::IsMember({"m", "cm", "mm"}));
  auto targets = std::make_shared<std::string>("compact");
  add_targets_option(sub, targets.get());
  commands.push_back({sub, [in, out, unit, targets] { return run_import(*in, *out, *unit, *targets); }});
}

void add_export(CLI::App& app, Commands& commands) {
  auto in = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  auto draco = std::make_shared<bool>(false);
  CLI::App* sub = app.add_subcommand("export", "Write a model as statismo 0.9 (.h5) or as a model .glb");
  sub->add_option("--model", *in, "rmorph model (.glb)")->required();
  sub->add_option("--out", *out, "output: .h5 (statismo 0.9, scalismo reads it) or .glb")->required();
  sub->add_flag("--draco", *draco, "compress a .glb's base mesh with KHR_draco_mesh_compression");
  auto targets = std::make_shared<std::string>("compact");
  add_targets_option(sub, targets.get());
  commands.push_back({sub, [in, out, draco, targets] { return run_export(*in, *out, *draco, *targets); }});
}

}  // namespace rmorph::cli
