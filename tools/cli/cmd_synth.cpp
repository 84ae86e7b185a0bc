// rmorph synth --out DIR [--count N] [--seed S] [--source procedural|ict] [--missing F] [--rotate DEG]
// [--noise MM] [--unit U] [--vertices MIN:MAX] [--ict PATH] [--texture N [--detail X]] [--preview PNG]: ground-truth scans
// (core/synth/dataset.hpp documents the files). --preview renders the first scans (up to 4), put back
// into the face frame with their true transform, with a tiny z-buffer rasterizer (Lambert shading of
// the vertex colours; holes show the grey background) into one PNG via stb_image_write.
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#define STB_IMAGE_WRITE_IMPLEMENTATION
#define STBI_WRITE_NO_STDIO
#include <stb/stb_image_write.h>

#include "commands.hpp"
#include "rmorph/io/file.hpp"
#include "rmorph/io/ply.hpp"
#include "rmorph/synth/dataset.hpp"
#include "terminal_progress.hpp"

namespace rmorph::cli {

namespace {

struct SynthArgs {
  std::string out, vertices = "5000:60000", preview, ict_path = RMORPH_DEFAULT_ICT;
  synth::DatasetOptions options;
};

/// Renders `scans` side by side (front and three-quarter views), each cell `size` pixels.
std::vector<std::uint8_t> render(const std::vector<synth::Scan>& scans, int size, int& width, int& height) {
  width = size * static_cast<int>(scans.size());
  height = 2 * size;
  std::vector<std::uint8_t> rgb(static_cast<std::size_t>(width) * height * 3, 90);
  std::vector<float> depth(static_cast<std::size_t>(width) * height, -1e30f);
  for (std::size_t s = 0; s < scans.size(); ++s) {
    const synth::Scan& scan = scans[s];
    const Eigen::Matrix4d inv = scan.transform().inverse();
    for (int view = 0; view < 2; ++view) {
      const double yaw = view == 0 ? 0.0 : 0.6;
      const Eigen::Matrix3d r = Eigen::AngleAxisd(yaw, Vector3d::UnitY()).toRotationMatrix();
      Matrix3Xf p(3, scan.mesh.num_vertices());
      for (Eigen::Index i = 0; i < p.cols(); ++i) {
        const Vector3d x = inv.topLeftCorner<3, 3>() * scan.mesh.positions.col(i).cast<double>() + inv.topRightCorner<3, 1>();
        p.col(i) = (r * x).cast<float>();
      }
      const double scale = size / 0.26;  // a 0.26 m window
      const int ox = static_cast<int>(s) * size + size / 2, oy = view * size + size / 2;
      const Vector3f light = Vector3f(0.3f, 0.4f, 1.0f).normalized();
      for (Eigen::Index t = 0; t < scan.mesh.num_triangles(); ++t) {
        const auto c = scan.mesh.triangles.col(t);
        Eigen::Vector2d q[3];
        for (int k = 0; k < 3; ++k) q[k] = Eigen::Vector2d(ox + scale * p(0, c[k]), oy - scale * p(1, c[k]));
        const Vector3f n = (p.col(c[1]) - p.col(c[0])).cross(p.col(c[2]) - p.col(c[0])).normalized();
        if (!(n.z() > 0.0f)) continue;  // back face
        const float shade = 0.25f + 0.75f * std::max(0.0f, n.dot(light));
        const double area = (q[1] - q[0]).x() * (q[2] - q[0]).y() - (q[1] - q[0]).y() * (q[2] - q[0]).x();
        if (std::abs(area) < 1e-12) continue;
        const int x0 = std::max(static_cast<int>(s) * size, static_cast<int>(std::floor(std::min({q[0].x(), q[1].x(), q[2].x()}))));
        const int x1 = std::min(static_cast<int>(s + 1) * size - 1, static_cast<int>(std::ceil(std::max({q[0].x(), q[1].x(), q[2].x()}))));
        const int y0 = std::max(view * size, static_cast<int>(std::floor(std::min({q[0].y(), q[1].y(), q[2].y()}))));
        const int y1 = std::min((view + 1) * size - 1, static_cast<int>(std::ceil(std::max({q[0].y(), q[1].y(), q[2].y()}))));
        for (int y = y0; y <= y1; ++y) {
          for (int x = x0; x <= x1; ++x) {
            const Eigen::Vector2d m(x + 0.5, y + 0.5);
            double w[3];
            for (int k = 0; k < 3; ++k) {
              const Eigen::Vector2d& a = q[(k + 1) % 3];
              const Eigen::Vector2d& b = q[(k + 2) % 3];
              w[k] = ((b - a).x() * (m - a).y() - (b - a).y() * (m - a).x()) / area;
            }
            if (w[0] < 0 || w[1] < 0 || w[2] < 0) continue;
            const float z = static_cast<float>(w[0] * p(2, c[0]) + w[1] * p(2, c[1]) + w[2] * p(2, c[2]));
            const std::size_t pix = static_cast<std::size_t>(y) * width + x;
            if (z <= depth[pix]) continue;
            depth[pix] = z;
            for (int ch = 0; ch < 3; ++ch) {
              const float col = static_cast<float>(w[0] * scan.mesh.colors(ch, c[0]) + w[1] * scan.mesh.colors(ch, c[1]) +
                                                   w[2] * scan.mesh.colors(ch, c[2]));
              rgb[pix * 3 + ch] = static_cast<std::uint8_t>(std::lround(255.0f * io::linear_to_srgb(std::clamp(col * shade, 0.0f, 1.0f))));
            }
          }
        }
      }
    }
  }
  return rgb;
}

int run_synth(SynthArgs& a, const CLI::App& command) {
  int lo = 0, hi = 0;
  char colon = 0;
  std::istringstream vs(a.vertices);
  if (!(vs >> lo >> colon >> hi) || colon != ':' || !vs.eof()) {
    return usage_error(command, "--vertices: expected MIN:MAX, got '" + a.vertices + "'");
  }
  a.options.scan.min_vertices = lo;
  a.options.scan.max_vertices = hi;
  a.options.ict_path = a.ict_path;
  // Without ../shared (a user's clone), --source ict takes the project's own packed copy of ICT's face
  // (tools/default-model: 100 modes, face part only).
  if (std::error_code none; a.ict_path == RMORPH_DEFAULT_ICT && !std::filesystem::exists(a.ict_path, none)) {
    a.options.ict_path = RMORPH_DEFAULT_ASSET;
  }
  {
    synth::ScanOptions check = a.options.scan;
    const auto f = synth::unit_factor(a.options.unit);
    if (!f.ok()) return usage_error(command, f.status().message());
    check.unit_factor = *f;
    if (const Status s = synth::validate(check); !s.ok()) return usage_error(command, s.message());
  }
  std::error_code ec;
  std::filesystem::create_directories(a.out, ec);
  if (ec) return fail(io_error(a.out + ": cannot create the folder (" + ec.message() + ")"));
  CancelToken cancel;
  cancel_on_interrupt(&cancel);
  TerminalProgress bar;
  const Status s = synth::write_dataset(a.out, a.options, &bar, &cancel);
  bar.finish();
  if (!s.ok()) return fail(s);
  if (!a.preview.empty()) {
    auto so = a.options.scan;
    so.unit_factor = *synth::unit_factor(a.options.unit);
    auto fc = synth::load_face_class(a.options.source, a.options.ict_path);
    if (!fc.ok()) return fail(fc.status());
    std::vector<synth::Scan> scans;
    for (int i = 0; i < std::min(a.options.count, 4); ++i) {
      auto scan = synth::make_scan(*fc, so, synth::scan_seed(a.options.seed, static_cast<std::uint64_t>(i)));
      if (!scan.ok()) return fail(scan.status());
      scans.push_back(std::move(*scan));
    }
    int w = 0, h = 0;
    const std::vector<std::uint8_t> rgb = render(scans, 320, w, h);
    std::vector<std::uint8_t> png;
    stbi_write_png_to_func([](void* ctx, void* data, int n) {
      auto* out = static_cast<std::vector<std::uint8_t>*>(ctx);
      out->insert(out->end(), static_cast<std::uint8_t*>(data), static_cast<std::uint8_t*>(data) + n);
    }, &png, w, h, 3, rgb.data(), w * 3);
    if (const Status ps = io::write_file_atomic(a.preview, png); !ps.ok()) return fail(ps);
  }
  std::fprintf(stderr, "rmorph: wrote %d scans to %s\n", a.options.count, a.out.c_str());
  return 0;
}

}  // namespace

void add_synth(CLI::App& app, Commands& commands) {
  auto a = std::make_shared<SynthArgs>();
  synth::DatasetOptions& o = a->options;
  CLI::App* sub = app.add_subcommand("synth", "Generate face scans with ground-truth correspondence");
  sub->add_option("--out", a->out, "output folder (created)")->required();
  sub->add_option("--count", o.count, "scans")->check(CLI::Range(1, 100000))->capture_default_str();
  sub->add_option("--seed", o.seed, "seed of the data set")->capture_default_str();
  sub->add_option("--source", o.source, "face shapes: procedural or ict")->check(CLI::IsMember({"procedural", "ict"}))->capture_default_str();
  sub->add_option("--ict", a->ict_path, "ict_face_identity.bin (or the packed tools/default-model/ict_face.bin, used when this is absent) for --source ict")->capture_default_str();
  sub->add_option("--missing", o.scan.missing, "fraction of each scan removed by holes and cuts, 0..0.6")
      ->check(CLI::Range(0.0, 0.6))->capture_default_str();
  sub->add_option("--rotate", o.scan.rotate_deg, "largest random rotation, degrees")->check(CLI::Range(0.0, 180.0))->capture_default_str();
  sub->add_option("--noise", o.scan.noise_mm, "Gaussian noise along the normal, mm")->check(CLI::Range(0.0, 100.0))->capture_default_str();
  sub->add_option("--outliers", o.scan.outlier_fraction, "fraction of outlier spikes")->check(CLI::Range(0.0, 0.1))->capture_default_str();
  sub->add_option("--color-noise", o.scan.color_noise, "colour noise (linear RGB sd)")->check(CLI::Range(0.0, 1.0))->capture_default_str();
  sub->add_option("--texture", o.scan.texture_size,
                  "also write each scan textured (OBJ + MTL + PNG of this many texels a side) and grey (.grey.ply); 0: no")
      ->check(CLI::Range(0, 8192))->capture_default_str();
  sub->add_option("--detail", o.scan.detail, "strength of the skin detail fixed to the surface in the texture (pores, freckles, moles, brows), 0..4")
      ->check(CLI::Range(0.0, 4.0))->capture_default_str();
  sub->add_option("--unit", o.unit, "scan unit: mm, cm or m")->check(CLI::IsMember({"mm", "cm", "m"}))->capture_default_str();
  sub->add_option("--vertices", a->vertices, "scan vertex count range MIN:MAX")->capture_default_str();
  sub->add_flag("--registered", o.registered,
                "also write scan_NNNN.example.ply: registered examples with holes (valid property), for rmorph build");
  sub->add_option("--preview", a->preview, "also render the first scans (up to 4) to this PNG");
  commands.push_back({sub, [a, sub] { return run_synth(*a, *sub); }});
}

}  // namespace rmorph::cli
