// rmorph_measure_real MODEL.glb SCAN... [--model-landmarks LANDMARKS.json] [--face-crop MM [--face-crop-unitless]] [--json OUT.json]
//
// How a model fits real scans (issue 17), the figures of its table: for every scan the unit and scale the
// alignment found, the fraction of the model matched, the distance scan → fit (RMS over the scan's
// vertices within 10 mm of the fitted surface, in the model's millimetres, so that a scan in no unit is
// measured too), the fraction of scan vertices within those 10 mm, the fit's warnings and its time (read
// + fit, wall clock, this process). With --model-landmarks (ICT-FaceKit's landmarks.json: 68 Multi-PIE
// vertex indices into the model) and a menpo `.ljson` beside a scan (same stem), the mean distance of the
// model's landmark vertices after the fit to the scan's landmarks, over the 51 off the jaw line (iBUG
// 17–67) and over all 68, in mm. Also the same distance on the overlap only ("ovl": scan vertices whose
// closest point on the fit is not on the fit's rim; RMS, median, fraction), which leaves out what lies
// beyond the model's surface (shoulders, the back of the head) but not hair over the scalp. --png DIR
// writes per scan the scan, the fit and the fit coloured by its worst overlap distance (white 0, red
// ≥ 5 mm, blue where no scan point lands), front and turned. --face-crop MM (with --model-landmarks) also
// cuts each scan to a ball of MM about the nose tip its fit found (iBUG 30; the face crop of 3D face
// recognition, FRGC's 100 mm), fits that face-only scan again from nothing and measures it the same way
// (row "face_crop" of --json); with --face-crop-unitless rescaled into no standard unit first. Not a timing benchmark: a measurement, printed as a table.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "rmorph/eval/surface_distance.hpp"
#include "rmorph/fit/fit.hpp"
#include "rmorph/io/file.hpp"
#include "rmorph/io/mesh_io.hpp"
#include "rmorph/io/model_file.hpp"
#include "rmorph/mesh/scan_matcher.hpp"
#include "rmorph/mesh/submesh.hpp"
#include "real_landmarks.hpp"
#include <Eigen/Geometry>
#define STB_IMAGE_WRITE_IMPLEMENTATION
#include <stb/stb_image_write.h>

namespace {

using namespace rmorph;
using Clock = std::chrono::steady_clock;

/// Renders meshes (model frame, model units) side by side, front and turned 0.6 rad about +Y, grey shaded
/// (Lambert), each in a window of `extent` model units: a look at what a fit did (--png).
std::vector<std::uint8_t> render(const std::vector<mesh::Mesh>& meshes, double extent, int size, int& width, int& height) {
  width = size * static_cast<int>(meshes.size());
  height = 2 * size;
  std::vector<std::uint8_t> rgb(static_cast<std::size_t>(width) * height * 3, 60);
  std::vector<float> depth(static_cast<std::size_t>(width) * height, -1e30f);
  for (std::size_t s = 0; s < meshes.size(); ++s) {
    const mesh::Mesh& m = meshes[s];
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();
    for (int view = 0; view < 2; ++view) {
      const Eigen::Matrix3d r = Eigen::AngleAxisd(view == 0 ? 0.0 : 0.6, Eigen::Vector3d::UnitY()).toRotationMatrix();
      const double scale = size / extent;
      const int ox = static_cast<int>(s) * size + size / 2, oy = view * size + size / 2;
      const Eigen::Vector3d light = Eigen::Vector3d(0.3, 0.4, 1.0).normalized();
      for (Eigen::Index t = 0; t < m.num_triangles(); ++t) {
        const auto c = m.triangles.col(t);
        if (!m.is_valid(c[0]) || !m.is_valid(c[1]) || !m.is_valid(c[2])) continue;
        Eigen::Vector3d p[3];
        Eigen::Vector2d q[3];
        for (int k = 0; k < 3; ++k) {
          p[k] = r * (m.positions.col(c[k]).cast<double>() - centre);
          q[k] = Eigen::Vector2d(ox + scale * p[k].x(), oy - scale * p[k].y());
        }
        const Eigen::Vector3d n = (p[1] - p[0]).cross(p[2] - p[0]).normalized();
        const double shade = 0.2 + 0.8 * std::abs(n.dot(light));
        const double area = (q[1] - q[0]).x() * (q[2] - q[0]).y() - (q[1] - q[0]).y() * (q[2] - q[0]).x();
        if (!(std::abs(area) > 1e-12)) continue;
        const int x0 = std::max(static_cast<int>(s) * size, static_cast<int>(std::floor(std::min({q[0].x(), q[1].x(), q[2].x()}))));
        const int x1 = std::min(static_cast<int>(s + 1) * size - 1, static_cast<int>(std::ceil(std::max({q[0].x(), q[1].x(), q[2].x()}))));
        const int y0 = std::max(view * size, static_cast<int>(std::floor(std::min({q[0].y(), q[1].y(), q[2].y()}))));
        const int y1 = std::min((view + 1) * size - 1, static_cast<int>(std::ceil(std::max({q[0].y(), q[1].y(), q[2].y()}))));
        for (int y = y0; y <= y1; ++y)
          for (int x = x0; x <= x1; ++x) {
            const Eigen::Vector2d pm(x + 0.5, y + 0.5);
            double w[3];
            for (int k = 0; k < 3; ++k) {
              const Eigen::Vector2d& a = q[(k + 1) % 3];
              const Eigen::Vector2d& b = q[(k + 2) % 3];
              w[k] = ((b - a).x() * (pm - a).y() - (b - a).y() * (pm - a).x()) / area;
            }
            if (w[0] < 0 || w[1] < 0 || w[2] < 0) continue;
            const float z = static_cast<float>(w[0] * p[0].z() + w[1] * p[1].z() + w[2] * p[2].z());
            const std::size_t pix = static_cast<std::size_t>(y) * width + x;
            if (z <= depth[pix]) continue;
            depth[pix] = z;
            for (int ch = 0; ch < 3; ++ch) {
              double tint = 1.0;  // a mesh with colours (the fit's error map) is drawn in them
              if (m.has_colors()) tint = w[0] * m.colors(ch, c[0]) + w[1] * m.colors(ch, c[1]) + w[2] * m.colors(ch, c[2]);
              rgb[pix * 3 + ch] = static_cast<std::uint8_t>(std::lround(235.0 * shade * std::clamp(tint, 0.0, 1.0)));
            }
          }
      }
    }
  }
  return rgb;
}

/// Distances scan → fit, in mm (`mm_per_scan_unit` converts the scan's unit): the RMS over the scan's valid
/// vertices within 10 mm of the fitted surface and their fraction, and the same on the overlap only (scan
/// vertices whose closest point on the fit is within 10 mm and not on the fit's boundary: its rim, the
/// neck cut, the eye and mouth openings, as a registration counts them, mesh::ScanMatcher, Turk & Levoy
/// 1994), which leaves out what lies beyond the model's surface. With `error_map`, the worst overlap
/// distance per fit vertex (−1 where no scan point lands) for --png.
struct Distances {
  Eigen::Index used = 0;        ///< valid scan vertices
  double rms = NAN;             ///< mm, over those within 10 mm (NaN when none)
  double within = 0.0;          ///< fraction of `used` within 10 mm
  eval::DistanceStats overlap;  ///< mm, over the overlap
  std::vector<double> vertex_err;
};

Distances scan_to_fit(const mesh::Mesh& scan, const mesh::Mesh& fitted, double mm_per_scan_unit, bool error_map) {
  Distances out;
  for (Eigen::Index i = 0; i < scan.num_vertices(); ++i) out.used += scan.is_valid(i) ? 1 : 0;
  Matrix3Xf pts(3, out.used);
  Eigen::Index n = 0;
  for (Eigen::Index i = 0; i < scan.num_vertices(); ++i)
    if (scan.is_valid(i)) pts.col(n++) = scan.positions.col(i);
  auto d = eval::point_to_surface(pts, fitted);
  double sum2 = 0.0;
  Eigen::Index within = 0;
  if (d.ok()) {
    for (Eigen::Index i = 0; i < d->size(); ++i) {
      const double mm = (*d)[i] * mm_per_scan_unit;
      if (mm <= 10.0) {
        sum2 += mm * mm;
        ++within;
      }
    }
  }
  out.rms = within > 0 ? std::sqrt(sum2 / static_cast<double>(within)) : NAN;
  out.within = static_cast<double>(within) / static_cast<double>(std::max<Eigen::Index>(1, out.used));
  std::vector<double> overlap_mm;
  out.vertex_err.assign(static_cast<std::size_t>(fitted.num_vertices()), -1.0);
  if (auto fit_matcher = mesh::ScanMatcher::build(fitted); fit_matcher.ok()) {
    for (Eigen::Index i = 0; i < pts.cols(); ++i) {
      const mesh::ScanMatch m = fit_matcher->match(pts.col(i).cast<double>(), Eigen::Vector3d::UnitZ(),
                                                   10.0 / mm_per_scan_unit, -2.0);
      if (!m.ok) continue;
      const double mm = m.distance * mm_per_scan_unit;
      overlap_mm.push_back(mm);
      if (!error_map) continue;
      // The error map's vertex: the nearest corner of the closest triangle (ScanMatch does not carry it).
      const mesh::ClosestPoint cp = fit_matcher->index().closest(pts.col(i).cast<double>(), 10.0 / mm_per_scan_unit);
      if (cp.triangle >= 0) {
        int k = 0;
        cp.barycentric.maxCoeff(&k);
        const auto v = static_cast<std::size_t>(fitted.triangles(k, cp.triangle));
        out.vertex_err[v] = std::max(out.vertex_err[v], mm);
      }
    }
  }
  out.overlap = eval::summarize(overlap_mm);
  return out;
}

/// The scan's valid vertices within `radius` (scan units) of `centre` (scan frame) and the triangles whose
/// three corners are all kept, as a mesh of its own (its own tessellation, holes and colours): the face
/// crop that 3D face recognition cuts from a head scan, a ball about the nose tip (FRGC's 100 mm).
StatusOr<mesh::Mesh> crop_ball(const mesh::Mesh& scan, const Eigen::Vector3d& centre, double radius) {
  std::vector<std::uint8_t> keep(static_cast<std::size_t>(scan.num_vertices()));
  for (Eigen::Index i = 0; i < scan.num_vertices(); ++i)
    keep[static_cast<std::size_t>(i)] = (scan.positions.col(i).cast<double>() - centre).norm() <= radius;
  return mesh::keep_vertices(scan, keep);
}

}  // namespace

int main(int argc, char** argv) {
  std::string model_path, model_landmarks, json_out, png_dir;
  std::vector<std::string> scans;
  fit::FitOptions fit_options;
  double face_crop_mm = 0.0;  // --face-crop MM (needs --model-landmarks)
  bool face_crop_unitless = false;  // --face-crop-unitless
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--model-landmarks" && i + 1 < argc) {
      model_landmarks = argv[++i];
    } else if (a == "--prior-log-scale" && i + 1 < argc) {
      fit_options.prior_log_scale = std::stod(argv[++i]);
    } else if (a == "--components-first" && i + 1 < argc) {
      fit_options.components_first = std::stoi(argv[++i]);
    } else if (a == "--refuse" && i + 1 < argc) {
      fit_options.refuse_mean_alpha2 = std::stod(argv[++i]);
    } else if (a == "--face-crop-unitless") {
      face_crop_unitless = true;
    } else if (a == "--face-crop" && i + 1 < argc) {
      face_crop_mm = std::stod(argv[++i]);
    } else if (a == "--png" && i + 1 < argc) {
      png_dir = argv[++i];
    } else if (a == "--json" && i + 1 < argc) {
      json_out = argv[++i];
    } else if (model_path.empty()) {
      model_path = a;
    } else {
      scans.push_back(a);
    }
  }
  if (model_path.empty() || scans.empty()) {
    std::fprintf(stderr, "usage: rmorph_measure_real MODEL.glb SCAN... [--model-landmarks L.json] [--face-crop MM] [--json OUT]\n");
    return 2;
  }
  if (face_crop_mm != 0.0 && (model_landmarks.empty() || !(face_crop_mm > 0.0) || !std::isfinite(face_crop_mm))) {
    std::fprintf(stderr, "--face-crop takes a radius in mm > 0 and needs --model-landmarks (the nose tip)\n");
    return 2;
  }
  auto model = io::read_model(model_path);
  if (!model.ok()) {
    std::fprintf(stderr, "%s\n", model.status().message().c_str());
    return 1;
  }
  const double model_mm = 1000.0 * fit::meters_per_unit(model->unit);  // mm per model unit
  std::vector<int> lm_vertices;
  if (!model_landmarks.empty()) {
    lm_vertices = bench::model_landmark_vertices(model_landmarks);
    if (lm_vertices.empty()) {
      std::fprintf(stderr, "%s: no landmarks_68_multipie\n", model_landmarks.c_str());
      return 1;
    }
  }
  auto prepared = fit::PreparedModel::create(*model);
  if (!prepared.ok()) {
    std::fprintf(stderr, "%s\n", prepared.status().message().c_str());
    return 1;
  }
  nlohmann::json out = nlohmann::json::array();
  std::printf("%-28s %8s %9s %9s %8s %8s %9s %8s %8s %8s %9s %7s  %s\n", "scan", "unit", "mm/unit", "start", "matched",
              "RMS mm", "within10", "ovl RMS", "ovl med", "overlap", "lm51 mm", "time s", "warnings");
  std::vector<double> rms_all, crop_rms_all;
  for (const std::string& path : scans) {
    nlohmann::json row;
    row["scan"] = path;
    const auto t0 = Clock::now();
    auto scan = io::read_mesh(path);
    if (!scan.ok()) {
      row["error"] = scan.status().message();
      std::printf("%-28s error: %s\n", std::filesystem::path(path).filename().c_str(), scan.status().message().c_str());
      out.push_back(row);
      continue;
    }
    auto r = fit::fit(*prepared, *scan, fit_options, path);
    const double seconds = std::chrono::duration<double>(Clock::now() - t0).count();
    row["seconds"] = seconds;
    if (!r.ok()) {
      row["error"] = r.status().message();
      std::printf("%-28s error: %s\n", std::filesystem::path(path).filename().c_str(), r.status().message().c_str());
      out.push_back(row);
      continue;
    }
    // Scan units → model mm through the fitted scale (x_scan = s·R·x_model + t).
    const double mm_per_scan_unit = model_mm / r->pose.scale;
    const mesh::Mesh fitted = fit::to_scan_frame(r->approximation, r->pose);
    const Distances dist = scan_to_fit(*scan, fitted, mm_per_scan_unit, !png_dir.empty());
    const Eigen::Index used = dist.used;
    const double rms = dist.rms;
    rms_all.push_back(rms);
    const eval::DistanceStats& overlap_stats = dist.overlap;
    const double rms_overlap = overlap_stats.rms;  // NaN when nothing overlaps
    const std::vector<double>& vertex_err = dist.vertex_err;
    row["rms_overlap_mm"] = rms_overlap;
    row["median_overlap_mm"] = overlap_stats.median;
    row["p95_overlap_mm"] = overlap_stats.p95;
    row["overlap_fraction"] = static_cast<double>(overlap_stats.count) / static_cast<double>(std::max<Eigen::Index>(1, used));
    row["mm_per_scan_unit"] = mm_per_scan_unit;
    row["matched_fraction"] = r->matched_fraction;
    row["fit_rms_mm"] = r->observed_rms * mm_per_scan_unit;  // approximation → scan over the matched vertices
    const Eigen::Index top = std::min<Eigen::Index>(r->alpha.size(), 10);
    row["mean_alpha2_top10"] = top > 0 ? r->alpha.head(top).squaredNorm() / static_cast<double>(top) : 0.0;
    row["mean_alpha2"] = r->alpha.size() > 0 ? r->alpha.squaredNorm() / static_cast<double>(r->alpha.size()) : 0.0;
    row["alignment_uncovered"] = r->alignment ? r->alignment->uncovered : -1.0;
    row["rms_mm"] = rms;
    row["within_10mm"] = dist.within;
    row["warnings"] = r->warnings;
    std::string start = "-";
    if (r->alignment) {
      row["scale_source"] = r->alignment->scale_source;
      row["unit_guess"] = r->alignment->scan_unit.unit;
      const auto& names = r->alignment->start_names;
      if (r->alignment->start >= 0) start = names[static_cast<std::size_t>(r->alignment->start)];
      row["start"] = start;
    }
    double lm51 = NAN, lm68 = NAN;
    const Eigen::Matrix3Xd scan_lm = bench::scan_landmarks(path);
    if (!lm_vertices.empty() && scan_lm.cols() == 68) {
      double s51 = 0.0, s68 = 0.0;
      int n51 = 0, n68 = 0;
      for (int k = 0; k < 68 && k < static_cast<int>(lm_vertices.size()); ++k) {
        const int v = lm_vertices[static_cast<std::size_t>(k)];
        if (v < 0 || v >= fitted.num_vertices() || !scan_lm.col(k).allFinite()) continue;
        const double e = (fitted.positions.col(v).cast<double>() - scan_lm.col(k)).norm() * mm_per_scan_unit;
        s68 += e;
        ++n68;
        if (k >= 17) {
          s51 += e;
          ++n51;
        }
      }
      if (n51 > 0) lm51 = s51 / n51;
      if (n68 > 0) lm68 = s68 / n68;
      row["landmarks51_mm"] = lm51;
      row["landmarks68_mm"] = lm68;
    }
    // --face-crop MM: the scan cut to a sphere of MM about the nose tip that this fit found (iBUG 30 of the
    // model's landmarks), as a face-only scan in its own tessellation, fitted again from nothing (its own
    // unit guess, alignment and fit) and measured the same way.
    std::string crop_line;
    if (face_crop_mm > 0.0 && lm_vertices.size() > 30 && lm_vertices[30] >= 0 && lm_vertices[30] < fitted.num_vertices()) {
      const Eigen::Vector3d nose = fitted.positions.col(lm_vertices[30]).cast<double>();
      mesh::Mesh crop = *crop_ball(*scan, nose, face_crop_mm / mm_per_scan_unit);  // keep flags of its size
      // --face-crop-unitless: the crop rescaled so that 200 mm become 1.25 units, about 6.3 times off from
      // 0.2 m read in metres and in inches: a face-only scan in no unit (photogrammetry).
      if (face_crop_unitless) crop.positions *= static_cast<float>(1.25 * mm_per_scan_unit / 200.0);
      nlohmann::json c;
      c["radius_mm"] = face_crop_mm;
      c["vertices"] = crop.num_vertices();
      char buf[512];
      const auto c0 = Clock::now();
      auto rc = fit::fit(*prepared, crop, fit_options, path + " (face crop)");
      c["seconds"] = std::chrono::duration<double>(Clock::now() - c0).count();
      if (!rc.ok()) {
        c["error"] = rc.status().message();
        std::snprintf(buf, sizeof buf, "  face crop %.0f mm: %lld vertices, error: %s", face_crop_mm,
                      static_cast<long long>(crop.num_vertices()), rc.status().message().c_str());
      } else {
        // The crop's own scale, so that a crop misplaced at another size shows in its figures.
        const double crop_mm = model_mm / rc->pose.scale;
        const Distances cd = scan_to_fit(crop, fit::to_scan_frame(rc->approximation, rc->pose), crop_mm, false);
        c["mm_per_scan_unit"] = crop_mm;
        c["matched_fraction"] = rc->matched_fraction;
        c["rms_mm"] = cd.rms;
        c["within_10mm"] = cd.within;
        c["rms_overlap_mm"] = cd.overlap.rms;
        c["median_overlap_mm"] = cd.overlap.median;
        c["warnings"] = rc->warnings;
        crop_rms_all.push_back(cd.rms);
        std::snprintf(buf, sizeof buf, "  face crop %.0f mm: %lld vertices, %.4g mm/unit, matched %.0f%%, RMS %.3f mm (%.0f%% within 10), ovl %.3f (median %.3f), %.2f s%s",
                      face_crop_mm, static_cast<long long>(crop.num_vertices()), crop_mm, 100.0 * rc->matched_fraction,
                      cd.rms, 100.0 * cd.within, cd.overlap.rms, cd.overlap.median, c["seconds"].get<double>(),
                      rc->warnings.empty() ? "" : (", warning: " + rc->warnings.front()).c_str());
      }
      crop_line = buf;
      row["face_crop"] = c;
    }
    if (!png_dir.empty()) {
      // The scan in the model frame (the fitted pose undone) beside the fit.
      mesh::Mesh in_model = *scan;
      const fit::Pose inv = r->pose.inverse();
      for (Eigen::Index i = 0; i < in_model.num_vertices(); ++i) {
        in_model.positions.col(i) = inv.apply(Eigen::Vector3d(in_model.positions.col(i).cast<double>())).cast<float>();
      }
      const Eigen::Vector3f lo = r->approximation.positions.rowwise().minCoeff(), hi = r->approximation.positions.rowwise().maxCoeff();
      int w = 0, h = 0;
      // The fit coloured by its worst overlap distance: white 0, red ≥ 5 mm, blue where no scan point lands.
      mesh::Mesh err_map = r->approximation;
      err_map.colors.resize(3, err_map.num_vertices());
      for (Eigen::Index v = 0; v < err_map.num_vertices(); ++v) {
        const double e = vertex_err[static_cast<std::size_t>(v)];
        const float f = static_cast<float>(std::clamp(e / 5.0, 0.0, 1.0));
        err_map.colors.col(v) = e < 0 ? Eigen::Vector3f(0.5f, 0.6f, 1.0f) : Eigen::Vector3f(1.0f, 1.0f - f, 1.0f - f);
      }
      const std::vector<std::uint8_t> rgb = render({in_model, r->approximation, err_map}, 1.3 * (hi - lo).maxCoeff(), 320, w, h);
      std::vector<std::uint8_t> png;
      stbi_write_png_to_func([](void* ctx, void* data, int n) {
        auto* o = static_cast<std::vector<std::uint8_t>*>(ctx);
        o->insert(o->end(), static_cast<std::uint8_t*>(data), static_cast<std::uint8_t*>(data) + n);
      }, &png, w, h, 3, rgb.data(), w * 3);
      const std::string name = png_dir + "/" + std::filesystem::path(path).stem().string() + ".png";
      if (const Status written = io::write_file_atomic(name, std::string(png.begin(), png.end())); !written.ok()) {
        std::fprintf(stderr, "%s\n", written.message().c_str());
      }
    }
    std::string warnings;
    for (const std::string& w : r->warnings) warnings += (warnings.empty() ? "" : "; ") + w;
    std::printf("%-28s %8s %9.4g %9s %7.0f%% %8.3f %8.0f%% %8.3f %8.3f %7.0f%% %9.2f %7.2f  %s\n",
                std::filesystem::path(path).filename().c_str(),
                r->alignment ? r->alignment->scale_source.c_str() : "-", mm_per_scan_unit, start.substr(0, 9).c_str(),
                100.0 * r->matched_fraction, rms, 100.0 * row["within_10mm"].get<double>(), rms_overlap, overlap_stats.median,
                100.0 * row["overlap_fraction"].get<double>(), lm51, seconds,
                warnings.c_str());
    if (!crop_line.empty()) std::printf("%s\n", crop_line.c_str());
    out.push_back(row);
  }
  const auto median = [](std::vector<double> v) -> double {
    std::erase_if(v, [](double x) { return !std::isfinite(x); });
    if (v.empty()) return NAN;
    std::sort(v.begin(), v.end());
    const std::size_t h = v.size() / 2;
    return v.size() % 2 ? v[h] : 0.5 * (v[h - 1] + v[h]);
  };
  std::printf("median RMS %.3f mm over %zu scans", median(rms_all), rms_all.size());
  if (!crop_rms_all.empty()) std::printf("; face crops %.3f mm over %zu", median(crop_rms_all), crop_rms_all.size());
  std::printf("\n");
  if (!json_out.empty()) {
    if (const Status s = io::write_file_atomic(json_out, out.dump(2) + "\n"); !s.ok()) {
      std::fprintf(stderr, "%s\n", s.message().c_str());
      return 1;
    }
  }
  return 0;
}
