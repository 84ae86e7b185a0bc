// rmorph_measure_texture MODEL.glb SCAN... [--model-landmarks LANDMARKS.json] [--reps N]
//
// What a scan's texture image gives the correspondence (issue 18 item 1), on real scans. Per scan:
// - its texture: images, texels, the fraction of triangles on an image;
// - its cylindrical image in the model's frame after the fit (256², correspond's default frame), drawn
//   with the texture and with the vertex colours only: the colour detail each holds (the mean absolute
//   difference of the green channel between horizontal neighbours, over pairs both covered) and the
//   median time to draw it over --reps runs (default 5; the texture's mip pyramid is built in each);
// - with --model-landmarks (ICT-FaceKit's landmarks.json) and the scan's landmarks in SCAN.ljson beside
//   it (james): the correspondence error at the 51 landmarks off the jaw line (iBUG 17–67), in mm, of
//   fit-only, fit+refine, fit+flow with the texture and fit+flow on vertex colours: each method's vertex
//   at a model landmark, put into the scan's frame by the fit's pose, against the scan's landmark. The
//   count of landmarks a method found, and its time (one run).
// A plain timing and measuring program; the scan and model reads are not timed.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "bench_util.hpp"
#include "real_landmarks.hpp"
#include "rmorph/fit/correspond.hpp"
#include "rmorph/io/mesh_io.hpp"
#include "rmorph/io/model_file.hpp"
#include "rmorph/param/cylinder.hpp"

using namespace rmorph;
using bench::Clock;
using bench::median;
using bench::since;

namespace {

/// Mean |G(x + 1, y) − G(x, y)| over horizontally neighbouring covered pixels.
double colour_detail(const param::CylImage& c) {
  double sum = 0.0;
  long count = 0;
  for (int y = 0; y < c.image.height; ++y) {
    for (int x = 0; x + 1 < c.image.width; ++x) {
      if (!c.image.covered(y, x) || !c.image.covered(y, x + 1)) continue;
      sum += std::abs(c.image.at(param::CylImage::kGreen, y, x + 1) - c.image.at(param::CylImage::kGreen, y, x));
      ++count;
    }
  }
  return count ? sum / static_cast<double>(count) : NAN;
}

}  // namespace

int main(int argc, char** argv) {
  std::string model_path, landmarks_path;
  std::vector<std::string> scans;
  int reps = 5;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--model-landmarks" && i + 1 < argc) {
      landmarks_path = argv[++i];
    } else if (a == "--reps" && i + 1 < argc) {
      reps = std::max(1, std::atoi(argv[++i]));
    } else if (model_path.empty()) {
      model_path = a;
    } else {
      scans.push_back(a);
    }
  }
  if (model_path.empty() || scans.empty()) {
    std::fprintf(stderr, "usage: rmorph_measure_texture MODEL.glb SCAN... [--model-landmarks L.json] [--reps N]\n");
    return 2;
  }
  auto model = io::read_model(model_path);
  if (!model.ok()) {
    std::fprintf(stderr, "%s\n", model.status().message().c_str());
    return 1;
  }
  auto prepared = fit::PreparedModel::create(*model);
  if (!prepared.ok()) {
    std::fprintf(stderr, "%s\n", prepared.status().message().c_str());
    return 1;
  }
  const std::vector<int> lm_vertices = landmarks_path.empty() ? std::vector<int>{} : bench::model_landmark_vertices(landmarks_path);
  if (!landmarks_path.empty() && lm_vertices.size() != 68) {
    std::fprintf(stderr, "%s: no 68 landmarks_68_multipie\n", landmarks_path.c_str());
    return 1;
  }
  const double mm_per_model_unit = 1000.0 * io::meters_per_unit(model->unit);
  const mesh::Mesh mean = model::mean_mesh(*model);
  auto frame = param::frame_from_mesh(mean, fit::CorrespondOptions{}.frame);
  if (!frame.ok()) {
    std::fprintf(stderr, "%s\n", frame.status().message().c_str());
    return 1;
  }
  std::printf("%d runs per drawing, medians\n", reps);
  for (const std::string& path : scans) {
    const std::string name = std::filesystem::path(path).filename().string();
    auto scan = io::read_mesh(path);
    if (!scan.ok()) {
      std::printf("%s: %s\n", name.c_str(), scan.status().message().c_str());
      continue;
    }
    long texels = 0;
    double textured = 0.0;
    if (scan->has_texture()) {
      for (const auto& im : scan->texture->images) texels += static_cast<long>(im->width) * im->height;
      textured = static_cast<double>((scan->texture->image.array() >= 0).count()) / static_cast<double>(scan->num_triangles());
    }
    std::printf("%s: %ld vertices, %ld triangles; texture: %zu images, %.1f Mtexels, %.1f %% of the triangles\n",
                name.c_str(), static_cast<long>(scan->num_vertices()), static_cast<long>(scan->num_triangles()),
                scan->has_texture() ? scan->texture->images.size() : std::size_t{0}, texels / 1e6, 100.0 * textured);
    auto fitted = fit::fit(*prepared, *scan, {}, path);
    if (!fitted.ok()) {
      std::printf("  fit: %s\n", fitted.status().message().c_str());
      continue;
    }
    const mesh::Mesh in_model = fitted->pose.inverse().apply(*scan);
    mesh::Mesh plain = in_model;
    plain.texture = nullptr;
    for (const bool with_texture : {true, false}) {
      if (with_texture && !scan->has_texture()) continue;
      std::vector<double> t;
      StatusOr<param::CylImage> c = internal_error("not run");
      for (int k = 0; k < reps; ++k) {
        const auto t0 = Clock::now();
        c = param::rasterize(with_texture ? in_model : plain, *frame);
        t.push_back(since(t0));
      }
      if (!c.ok()) {
        std::printf("  rasterize: %s\n", c.status().message().c_str());
        continue;
      }
      std::printf("  cylindrical image %dx%d from the %-15s colour detail %.4f   %.1f ms\n", frame->width, frame->height,
                  with_texture ? "texture:" : "vertex colours:", colour_detail(*c), 1e3 * median(t));
    }

    const Eigen::Matrix3Xd scan_lm = bench::scan_landmarks(path);
    if (lm_vertices.empty() || scan_lm.cols() != 68) continue;
    struct Run {
      const char* name;
      fit::CorrespondMethod method;
      bool texture;
    };
    const Run runs[] = {{"fit-only", fit::CorrespondMethod::kFitOnly, true},
                        {"fit+refine", fit::CorrespondMethod::kFitRefine, true},
                        {"fit+flow, texture", fit::CorrespondMethod::kFitFlow, true},
                        {"fit+flow, vertex colours", fit::CorrespondMethod::kFitFlow, false}};
    const double mm_per_scan_unit = mm_per_model_unit / fitted->pose.scale;
    for (const Run& run : runs) {
      if (run.method == fit::CorrespondMethod::kFitFlow && run.texture && !scan->has_texture()) continue;
      mesh::Mesh s = *scan;
      if (!run.texture) s.texture = nullptr;
      fit::CorrespondOptions o;
      o.method = run.method;
      const auto t0 = Clock::now();
      auto c = fit::correspond(*prepared, s, o, path);
      const double seconds = since(t0);
      if (!c.ok()) {
        std::printf("  %-26s %s\n", run.name, c.status().message().c_str());
        continue;
      }
      double sum = 0.0;
      int found = 0, asked = 0;
      for (int k = 17; k < 68; ++k) {
        const int v = lm_vertices[static_cast<std::size_t>(k)];
        if (!scan_lm.col(k).allFinite()) continue;
        ++asked;
        if (!c->warped.is_valid(v)) continue;
        const Vector3d p = c->pose.apply(Vector3d(c->warped.positions.col(v).cast<double>()));
        sum += (p - scan_lm.col(k)).norm() * mm_per_scan_unit;
        ++found;
      }
      std::printf("  %-26s landmarks 17-67: %.2f mm mean over %d of %d found   %.2f s\n", run.name,
                  found ? sum / found : NAN, found, asked, seconds);
    }
  }
  return 0;
}
