// Writing a ground-truth data set of `rmorph synth`: scans, per-vertex truth, true faces and a manifest,
// each through io::write_file_atomic (no half-written file after a crash or Ctrl-C).
#include "rmorph/synth/dataset.hpp"

#include <cstdio>
#include <nlohmann/json.hpp>

#include "rmorph/io/file.hpp"
#include "rmorph/io/ply.hpp"

namespace rmorph::synth {

namespace {

nlohmann::json to_json(const VectorXd& v) {
  nlohmann::json a = nlohmann::json::array();
  for (const double x : v) a.push_back(x);
  return a;
}

std::string stem_of(int index) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "scan_%04d", index);
  return buf;
}

}  // namespace

StatusOr<double> unit_factor(const std::string& unit) {
  if (unit == "mm") return 1000.0;
  if (unit == "cm") return 100.0;
  if (unit == "m") return 1.0;
  return invalid_argument("unit: expected mm, cm or m, got '" + unit + "'");
}

StatusOr<FaceClass> load_face_class(const std::string& source, const std::string& ict_path) {
  if (source == "procedural") return procedural_face_class();
  if (source != "ict") return invalid_argument("source: expected procedural or ict, got '" + source + "'");
  RMORPH_ASSIGN_OR_RETURN(const std::vector<std::uint8_t> bytes, io::read_file(ict_path));
  return ict_face_class(bytes, io::file_name(ict_path));
}

StatusOr<ScanFiles> encode_scan(const Scan& scan, int index, const std::string& unit) {
  ScanFiles f;
  f.stem = stem_of(index);
  RMORPH_ASSIGN_OR_RETURN(f.ply, io::write_ply_bytes(scan.mesh));
  RMORPH_ASSIGN_OR_RETURN(f.face_ply, io::write_ply_bytes(scan.face));
  f.truth_bin = truth_binary(scan);
  if (scan.mesh.has_texture()) {
    RMORPH_ASSIGN_OR_RETURN(f.textured, io::textured_obj_files(scan.mesh, f.stem));
    mesh::Mesh grey = scan.mesh;
    grey.colors.resize(3, 0);
    grey.texture = nullptr;
    RMORPH_ASSIGN_OR_RETURN(f.grey_ply, io::write_ply_bytes(grey));
  }
  nlohmann::json j;
  j["format"] = "rmorph-synth-truth 1";
  j["scan"] = f.stem + ".ply";
  if (scan.mesh.has_texture()) {
    j["textured"] = f.stem + ".obj";
    j["grey"] = f.stem + ".grey.ply";
  }
  j["truth"] = f.stem + ".truth.bin";
  j["face"] = f.stem + ".face.ply";
  j["reference"] = "reference.ply";
  j["unit"] = unit;
  j["vertices"] = scan.mesh.num_vertices();
  j["triangles"] = scan.mesh.num_triangles();
  j["complete_vertices"] = scan.complete_vertices;
  j["missing_fraction"] = scan.missing_fraction;
  j["noise_m"] = scan.noise_m;
  std::int64_t outliers = 0;
  for (const auto o : scan.outlier) outliers += o;
  j["outliers"] = outliers;
  j["shape_coefficients"] = to_json(scan.shape_coefficients);
  j["color_coefficients"] = to_json(scan.color_coefficients);
  nlohmann::json rot = nlohmann::json::array();
  for (int r = 0; r < 3; ++r) rot.push_back({scan.rotation(r, 0), scan.rotation(r, 1), scan.rotation(r, 2)});
  j["rotation"] = rot;
  j["translation_m"] = {scan.translation.x(), scan.translation.y(), scan.translation.z()};
  j["scale"] = scan.scale;
  j["unit_factor"] = scan.unit_factor;
  const Eigen::Matrix4d m = scan.transform();
  nlohmann::json mt = nlohmann::json::array();
  for (int r = 0; r < 4; ++r) mt.push_back({m(r, 0), m(r, 1), m(r, 2), m(r, 3)});
  j["transform"] = mt;
  j["transform_note"] = "x_scan = transform * [x_face_m; 1]; x_face = barycentric combination on face.ply";
  f.truth_json = j.dump(1) + "\n";
  return f;
}

Status write_dataset(const std::string& dir, const DatasetOptions& options, ProgressSink* progress,
                     const CancelToken* cancel) {
  if (options.count < 1 || options.count > 100000) return invalid_argument("count: must be in 1..100000");
  RMORPH_ASSIGN_OR_RETURN(const double factor, unit_factor(options.unit));
  ScanOptions so = options.scan;
  so.unit_factor = factor;
  RMORPH_RETURN_IF_ERROR(validate(so));
  report_progress(progress, "synth", 0.0, "face class");
  RMORPH_ASSIGN_OR_RETURN(const FaceClass fc, load_face_class(options.source, options.ict_path));
  const std::string base = dir.empty() ? std::string(".") : dir;
  RMORPH_ASSIGN_OR_RETURN(const std::vector<std::uint8_t> ref, io::write_ply_bytes(fc.reference));
  RMORPH_RETURN_IF_ERROR(io::write_file_atomic(base + "/reference.ply", ref));
  nlohmann::json manifest;
  manifest["format"] = "rmorph-synth-dataset 1";
  manifest["generator"] = "rmorph synth";
  manifest["seed"] = options.seed;
  manifest["count"] = options.count;
  manifest["source"] = fc.source;
  manifest["unit"] = options.unit;
  manifest["reference"] = "reference.ply";
  manifest["reference_vertices"] = fc.num_vertices();
  manifest["shape_components"] = fc.shape_components();
  manifest["color_components"] = fc.color_components();
  manifest["shape_variances_m2"] = to_json(fc.shape_variances);
  manifest["color_variances"] = to_json(fc.color_variances);
  manifest["options"] = {{"min_vertices", so.min_vertices}, {"max_vertices", so.max_vertices},
                         {"missing", so.missing},           {"rotate_deg", so.rotate_deg},
                         {"translate_m", so.translate_m},   {"scale_jitter", so.scale_jitter},
                         {"noise_mm", so.noise_mm},         {"outlier_fraction", so.outlier_fraction},
                         {"outlier_mm", so.outlier_mm},     {"color_noise", so.color_noise},
                         {"texture_size", so.texture_size}, {"detail", so.detail}};
  nlohmann::json scans = nlohmann::json::array();
  for (int i = 0; i < options.count; ++i) {
    if (is_cancelled(cancel)) return cancelled();
    report_progress(progress, "synth", static_cast<double>(i) / options.count, "scans");
    RMORPH_ASSIGN_OR_RETURN(const Scan scan, make_scan(fc, so, scan_seed(options.seed, static_cast<std::uint64_t>(i))));
    RMORPH_ASSIGN_OR_RETURN(const ScanFiles f, encode_scan(scan, i, options.unit));
    RMORPH_RETURN_IF_ERROR(io::write_file_atomic(base + "/" + f.stem + ".ply", f.ply));
    RMORPH_RETURN_IF_ERROR(io::write_file_atomic(base + "/" + f.stem + ".truth.bin", f.truth_bin));
    RMORPH_RETURN_IF_ERROR(io::write_file_atomic(base + "/" + f.stem + ".face.ply", f.face_ply));
    RMORPH_RETURN_IF_ERROR(io::write_file_atomic(base + "/" + f.stem + ".truth.json", f.truth_json));
    for (const io::NamedFile& t : f.textured) RMORPH_RETURN_IF_ERROR(io::write_file_atomic(base + "/" + t.name, t.bytes));
    if (!f.grey_ply.empty()) RMORPH_RETURN_IF_ERROR(io::write_file_atomic(base + "/" + f.stem + ".grey.ply", f.grey_ply));
    if (options.registered) {
      ExampleOptions eo;
      eo.missing = so.missing;
      eo.noise_mm = so.noise_mm;
      eo.color_noise = so.color_noise;
      RMORPH_ASSIGN_OR_RETURN(mesh::Mesh ex, make_registered_example(fc, eo, scan_seed(options.seed ^ 0x5eedULL,
                                                                                        static_cast<std::uint64_t>(i))));
      ex.positions *= static_cast<float>(factor);
      RMORPH_ASSIGN_OR_RETURN(const std::vector<std::uint8_t> bytes, io::write_ply_bytes(ex));
      RMORPH_RETURN_IF_ERROR(io::write_file_atomic(base + "/" + f.stem + ".example.ply", bytes));
    }
    nlohmann::json entry = {{"scan", f.stem + ".ply"}, {"truth", f.stem + ".truth.json"},
                            {"vertices", scan.mesh.num_vertices()}, {"missing_fraction", scan.missing_fraction}};
    if (!f.textured.empty()) {
      entry["textured"] = f.stem + ".obj";
      entry["grey"] = f.stem + ".grey.ply";
    }
    scans.push_back(entry);
  }
  manifest["scans"] = scans;
  RMORPH_RETURN_IF_ERROR(io::write_file_atomic(base + "/dataset.json", manifest.dump(1) + "\n"));
  report_progress(progress, "synth", 1.0, "done");
  return ok_status();
}

}  // namespace rmorph::synth
