// rmorph import MODEL.h5 --out MODEL.glb [--unit mm]: a statismo / Basel Face Model HDF5 file as an rmorph
// model (rmorph/io/statismo.hpp says what is read and how it maps).
// rmorph export --model MODEL.glb --out OUT.h5|OUT.glb [--draco]: the model as statismo 0.9 (shape; colour
// and expression when present; σ² as noiseVariance; landmarks) or rewritten as a model GLB.
// rmorph export --model MODEL.glb [--coefficients C.json] [--caricature F] --out OUT.glb|.ply|.obj [--draco]:
// one face of the model (DESIGN.md §6), in the model's frame: instance(F·α, F·β, γ) (eq. 1; the paper's
// caricature at F = 2, anti-face at −1; an expression γ is kept as it is). C.json holds "alpha" (k_s
// numbers, required), "beta" (k_t, optional) and "gamma" (k_e, optional) — `rmorph fit --report` writes
// such a file; without it the face is the mean. A .ply or .obj is always one face; a .glb is one face
// when --coefficients or --caricature is given. A glTF is in metres, as every glTF rmorph writes.
#include <cmath>
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "commands.hpp"
#include "rmorph/io/file.hpp"
#include "rmorph/io/model_file.hpp"
#include "rmorph/io/statismo.hpp"
#include "rmorph/io/mesh_io.hpp"
#include "rmorph/model/linear_model.hpp"
#include "rmorph/model/morphable_model.hpp"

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

/// The coefficient vector `key` of `j` (`count` numbers); absent: zeros unless `required`.
StatusOr<VectorXd> coefficients_of(const nlohmann::json& j, const char* key, Eigen::Index count, bool required,
                                   const std::string& name) {
  if (!j.contains(key)) {
    if (required) return invalid_data(name + ": no \"" + key + "\" array (the shape coefficients)");
    return VectorXd(VectorXd::Zero(count));
  }
  const nlohmann::json& a = j.at(key);
  if (!a.is_array() || static_cast<Eigen::Index>(a.size()) != count) {
    return invalid_data(name + ": \"" + key + "\" must be an array of " + std::to_string(count) +
                        " numbers (the model's components), it has " + (a.is_array() ? std::to_string(a.size()) : "none"));
  }
  VectorXd v(count);
  for (Eigen::Index i = 0; i < count; ++i) {
    const nlohmann::json& x = a.at(static_cast<std::size_t>(i));
    if (!x.is_number() || !std::isfinite(x.get<double>()))
      return invalid_data(name + ": \"" + key + "\"[" + std::to_string(i) + "] is not a finite number");
    v(i) = x.get<double>();
  }
  return v;
}

/// One face of `model`: the coefficients of `coefficients` (a JSON file; empty: the mean) times `factor`.
StatusOr<mesh::Mesh> export_face(const model::MorphableModel& model, const std::string& coefficients, double factor) {
  VectorXd alpha = VectorXd::Zero(model.shape.components()), beta = VectorXd::Zero(model.texture.components()),
           gamma = VectorXd::Zero(model.expression.components());
  if (!coefficients.empty()) {
    RMORPH_ASSIGN_OR_RETURN(const auto bytes, io::read_file(coefficients));
    const std::string name = io::file_name(coefficients);
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(bytes.begin(), bytes.end());
    } catch (const std::exception& e) {
      return invalid_data(name + ": not JSON (" + e.what() + ")");
    }
    if (!j.is_object()) return invalid_data(name + ": expected an object with \"alpha\" (and \"beta\", \"gamma\")");
    RMORPH_ASSIGN_OR_RETURN(alpha, coefficients_of(j, "alpha", model.shape.components(), true, name));
    RMORPH_ASSIGN_OR_RETURN(beta, coefficients_of(j, "beta", model.texture.components(), false, name));
    RMORPH_ASSIGN_OR_RETURN(gamma, coefficients_of(j, "gamma", model.expression.components(), false, name));
  }
  return model::instance(model, factor * alpha, factor * beta, gamma);
}

int run_export(const std::string& in, const std::string& out, bool draco, const std::string& targets,
               const std::string& coefficients, std::optional<double> caricature) {
  if (caricature && !std::isfinite(*caricature)) return fail(invalid_argument("--caricature must be a finite number"));
  if (caricature && coefficients.empty()) {
    return fail(invalid_argument("--caricature needs --coefficients: the face to exaggerate (the mean's caricature "
                                 "is the mean)"));
  }
  auto model = io::read_model(in);
  if (!model.ok()) return fail(model.status());
  const bool one_face = caricature.has_value() || !coefficients.empty();
  if (ends_with(out, ".ply") || ends_with(out, ".obj") || (ends_with(out, ".glb") && one_face)) {
    auto face = export_face(*model, coefficients, caricature.value_or(1.0));
    if (!face.ok()) return fail(face.status());
    io::GlbWriteOptions glb;
    glb.draco = draco;
    const Status s = ends_with(out, ".glb") ? io::write_mesh_glb(out, *face, io::meters_per_unit(model->unit), glb)
                                            : io::write_mesh(out, *face, draco);
    if (!s.ok()) return fail(s);
    char times[48] = "";
    if (caricature) std::snprintf(times, sizeof times, " x %g", *caricature);
    std::printf("wrote %s: %s%s, %lld vertices, model frame (%s)\n", out.c_str(),
                coefficients.empty() ? "the mean face" : ("the face of " + io::file_name(coefficients)).c_str(), times,
                static_cast<long long>(face->num_vertices()), ends_with(out, ".glb") ? "metres" : model->unit.c_str());
    return 0;
  }
  if (one_face) {
    return fail(invalid_argument(io::file_name(out) + ": --coefficients and --caricature write one face, as .glb, .ply "
                                                      "or .obj"));
  }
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
  return fail(invalid_argument(io::file_name(out) + ": a model is exported as .h5 (statismo) or .glb, one face as "
                                                    ".glb, .ply or .obj"));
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
  auto coefficients = std::make_shared<std::string>();
  auto caricature = std::make_shared<std::optional<double>>();
  CLI::App* sub = app.add_subcommand("export", "Write a model as statismo 0.9 (.h5) or a model .glb; or one face of it");
  sub->add_option("--model", *in, "rmorph model (.glb)")->required();
  sub->add_option("--out", *out, "output: .h5 (statismo 0.9, scalismo reads it) or .glb (the model); one face: .ply, "
                                 ".obj, or .glb with --coefficients / --caricature")->required();
  sub->add_option("--coefficients", *coefficients,
                  "JSON with \"alpha\" (and \"beta\", \"gamma\"), e.g. a fit --report: export that face");
  sub->add_option("--caricature", *caricature, "export the face with its coefficients times F (2: caricature, "
                                              "-1: anti-face)");
  sub->add_flag("--draco", *draco, "compress a .glb's base mesh with KHR_draco_mesh_compression");
  auto targets = std::make_shared<std::string>("compact");
  add_targets_option(sub, targets.get());
  commands.push_back({sub, [in, out, draco, targets, coefficients, caricature] {
                        return run_export(*in, *out, *draco, *targets, *coefficients, *caricature);
                      }});
}

}  // namespace rmorph::cli
