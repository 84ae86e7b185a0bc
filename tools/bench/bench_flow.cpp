// Benchmark of rmorph's masked multi-channel optical flow (core/flow, the paper's sec. 2.2) against
// OpenCV 4.6's DIS optical flow (Kroeger et al., ECCV 2016; medium preset) and Farneback's polynomial
// expansion flow (SCIA 2003), all on the r channel of a face-like cylindrical image at 256² and 512², in
// one process, single-threaded (cv::setNumThreads(1): rmorph's flow is single-threaded, as in wasm).
//
// Pairs with known flow, d a smooth non-rigid displacement (about ±3 px at 256², scaled with the size)
// plus a translation of (2.5, −1.5) px at 256²:
//  - "head": I₁ = r(φ, h) of an analytic head (cylinder radius, nose, brows, eye sockets, cheeks, lips,
//    chin, fine relief of 0.05 mm), I₂(q) = I₁(q − d(q)); full masks.
//  - "face": the synth face class's mean face (rmorph/synth/face_class.hpp) rasterised by core/param into
//    its cylinder frame cropped to 80 % of its φ and h ranges, and the same mesh with every vertex moved
//    by d(its image position) in the image: the true flow is d(p) up to the piecewise-linear rasterisation;
//    rmorph gets the rasterisation masks, OpenCV the mean r in uncovered pixels.
// OpenCV needs 8-bit images, so r is quantised to 0…255 over its covered range; rmorph runs on that
// quantised image too ("rmorph_u8") and on the float image ("rmorph"). End-point error (EPE): mean
// ‖v − v_true‖ in pixels over the pixels ≥ 1/16 of the size from the border, covered in I₁, whose true
// target is covered in I₂.
//
// Run: rmorph_bench_flow --benchmark_repetitions=15 --benchmark_enable_random_interleaving=true
//      --benchmark_report_aggregates_only=true
// After the runs it prints, per size, each method's median CPU time (single-threaded work on a shared
// machine: CPU time is steadier than wall time), its ratio to Farneback's and to DIS's, and its EPE.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <numbers>
#include <opencv2/core.hpp>
#include <opencv2/video/tracking.hpp>
#include <string>
#include <vector>

#include "rmorph/flow/flow.hpp"
#include "rmorph/param/cylinder.hpp"
#include "rmorph/param/image.hpp"
#include "rmorph/synth/face_class.hpp"

namespace {

using namespace rmorph;

double gauss(double x, double y, double cx, double cy, double sx, double sy) {
  const double a = (x - cx) / sx, b = (y - cy) / sy;
  return std::exp(-0.5 * (a * a + b * b));
}

/// r (metres) of an analytic head at cylinder angle φ (radians, 0 at the nose) and height h (metres).
double head_r(double phi, double h) {
  double r = 0.085 + 0.012 * std::cos(phi) - 0.004 * h / 0.1 - 0.02 * (h / 0.12) * (h / 0.12);
  r += 0.022 * gauss(phi, h, 0.0, 0.0, 0.10, 0.035);           // nose
  r += 0.008 * gauss(phi, h, 0.0, -0.035, 0.12, 0.012);        // nose tip and nostrils
  r -= 0.010 * gauss(std::abs(phi), h, 0.32, 0.035, 0.12, 0.014);  // eye sockets
  r += 0.006 * gauss(std::abs(phi), h, 0.30, 0.058, 0.20, 0.010);  // brows
  r += 0.006 * gauss(std::abs(phi), h, 0.55, -0.02, 0.25, 0.03);   // cheeks
  r += 0.005 * gauss(phi, h, 0.0, -0.065, 0.22, 0.006);        // upper lip
  r -= 0.003 * gauss(phi, h, 0.0, -0.075, 0.20, 0.003);        // mouth line
  r += 0.004 * gauss(phi, h, 0.0, -0.085, 0.18, 0.006);        // lower lip
  r += 0.006 * gauss(phi, h, 0.0, -0.115, 0.25, 0.015);        // chin
  // Fine relief (skin, scanner texture): six plane waves of 0.05 mm, wavelengths 4–9 mm.
  for (int i = 0; i < 6; ++i) {
    const double a = 0.7 * i + 0.3;
    r += 0.00005 * std::sin((std::cos(a) * phi * 0.09 + std::sin(a) * h) * (2 * std::numbers::pi / (0.004 + 0.001 * i)) + i);
  }
  return r;
}

struct Pair {
  int size = 0;
  int source = 0;                     // 0: analytic head, 1: rasterised synth face
  std::vector<std::uint8_t> measure;  // pixels the EPE is taken over
  param::Image i1, i2, i1_u8, i2_u8;  // float r, and r quantised to 0…255 (as floats)
  cv::Mat m1, m2;                     // the 8-bit images OpenCV gets
  flow::FlowField truth;
};

/// The displacement on I₂'s grid, in pixels of a size × size image.
void displacement(double x, double y, int size, double* dx, double* dy) {
  const double s = size / 256.0;
  const double xs = x / s, ys = y / s;  // 256²-equivalent coordinates
  *dx = s * (2.5 + 3.0 * std::sin(2 * std::numbers::pi * ys / 150.0 + 0.3) * std::cos(2 * std::numbers::pi * xs / 200.0));
  *dy = s * (-1.5 + 2.4 * std::cos(2 * std::numbers::pi * xs / 170.0 - 0.5));
}

/// Fills the 8-bit images from the float r (over its covered range; uncovered pixels get the mean).
void quantise(Pair& p) {
  const int size = p.size;
  double lo = 1e9, hi = -1e9, sum = 0.0;
  long n = 0;
  for (const param::Image* im : {&p.i1, &p.i2})
    for (std::size_t i = 0; i < im->pixels(); ++i)
      if (im->mask[i]) {
        lo = std::min(lo, static_cast<double>(im->data[i]));
        hi = std::max(hi, static_cast<double>(im->data[i]));
        sum += im->data[i];
        ++n;
      }
  const double mean = sum / static_cast<double>(std::max(n, 1L));
  p.i1_u8 = p.i1;
  p.i2_u8 = p.i2;
  p.m1 = cv::Mat(size, size, CV_8UC1);
  p.m2 = cv::Mat(size, size, CV_8UC1);
  for (int k = 0; k < 2; ++k) {
    const param::Image& im = k == 0 ? p.i1 : p.i2;
    param::Image& q = k == 0 ? p.i1_u8 : p.i2_u8;
    cv::Mat& m = k == 0 ? p.m1 : p.m2;
    for (int y = 0; y < size; ++y)
      for (int x = 0; x < size; ++x) {
        const double r = im.covered(y, x) ? im.at(0, y, x) : mean;
        const auto v = static_cast<int>(std::lround(255.0 * (r - lo) / (hi - lo)));
        m.at<std::uint8_t>(y, x) = static_cast<std::uint8_t>(std::clamp(v, 0, 255));
        q.at(0, y, x) = static_cast<float>(std::clamp(v, 0, 255));
      }
  }
}

/// Pixels ≥ size/16 from the border, covered in I₁, whose true target is covered in I₂.
void measure_region(Pair& p) {
  const int m = p.size / 16;
  p.measure.assign(p.i1.pixels(), 0);
  for (int y = m; y < p.size - m; ++y)
    for (int x = m; x < p.size - m; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * p.size + x;
      const int tx = static_cast<int>(std::lround(x + p.truth.u[i])), ty = static_cast<int>(std::lround(y + p.truth.v[i]));
      p.measure[i] = p.i1.mask[i] && tx >= 0 && ty >= 0 && tx < p.size && ty < p.size && p.i2.covered(ty, tx) ? 1 : 0;
    }
}

/// The analytic head: I₂(q) = I₁(q − d(q)), the true flow solves v = d(p + v).
void analytic_pair(Pair& p) {
  const int size = p.size;
  // φ ∈ [−1.1, 1.1] rad, h ∈ [−0.14, 0.11] m; row 0 at the top (largest h), as param::Image says.
  auto r_at = [&](double x, double y) {
    const double phi = -1.1 + 2.2 * x / (size - 1);
    const double h = 0.11 - 0.25 * y / (size - 1);
    return head_r(phi, h);
  };
  p.i1 = param::Image::zeros(size, size, 1);
  p.i2 = param::Image::zeros(size, size, 1);
  std::fill(p.i1.mask.begin(), p.i1.mask.end(), 1);
  std::fill(p.i2.mask.begin(), p.i2.mask.end(), 1);
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      double dx, dy;
      displacement(x, y, size, &dx, &dy);
      p.i1.at(0, y, x) = static_cast<float>(r_at(x, y));
      p.i2.at(0, y, x) = static_cast<float>(r_at(x - dx, y - dy));
    }
  p.truth = flow::FlowField::zeros(size, size);
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      double vx = 0, vy = 0;
      for (int it = 0; it < 60; ++it) displacement(x + vx, y + vy, size, &vx, &vy);
      p.truth.u[static_cast<std::size_t>(y) * size + x] = static_cast<float>(vx);
      p.truth.v[static_cast<std::size_t>(y) * size + x] = static_cast<float>(vy);
    }
}

/// The synth face class's mean face rasterised (core/param) into a frame cropped to the face, and again
/// with every vertex moved in the image by d(its image position): the true flow on I₁'s grid is d(p), up
/// to the piecewise-linear rasterisation between vertices.
bool face_pair(Pair& p) {
  const int size = p.size;
  auto fc = synth::procedural_face_class();
  if (!fc.ok()) return false;
  const mesh::Mesh& ref = fc->reference;
  param::FrameOptions fo;
  fo.width = size;
  fo.height = size;
  auto frame = param::frame_from_mesh(ref, fo);
  if (!frame.ok()) return false;
  const double pc = 0.5 * (frame->phi_min + frame->phi_max), ph = 0.5 * (frame->phi_max - frame->phi_min);
  const double hc = 0.5 * (frame->h_min + frame->h_max), hh = 0.5 * (frame->h_max - frame->h_min);
  frame->phi_min = pc - 0.8 * ph;
  frame->phi_max = pc + 0.8 * ph;
  frame->h_min = hc - 0.8 * hh;
  frame->h_max = hc + 0.8 * hh;
  mesh::Mesh moved = ref;
  for (Eigen::Index i = 0; i < ref.num_vertices(); ++i) {
    const param::CylCoord c = frame->to_cylinder(ref.positions.col(i).cast<double>());
    const Eigen::Vector2d xy = frame->to_image(c.phi, c.h);
    double dx, dy;
    displacement(xy.x(), xy.y(), size, &dx, &dy);
    const Eigen::Vector2d ph2 = frame->from_image(xy + Eigen::Vector2d(dx, dy));
    moved.positions.col(i) = frame->from_cylinder({ph2.x(), ph2.y(), c.r}).cast<float>();
  }
  auto a = param::rasterize(ref, *frame);
  auto b = param::rasterize(moved, *frame);
  if (!a.ok() || !b.ok()) return false;
  p.i1 = param::Image::zeros(size, size, 1);
  p.i2 = param::Image::zeros(size, size, 1);
  p.i1.mask = a->image.mask;
  p.i2.mask = b->image.mask;
  std::copy(a->image.plane(param::CylImage::kR), a->image.plane(param::CylImage::kR) + p.i1.pixels(), p.i1.data.begin());
  std::copy(b->image.plane(param::CylImage::kR), b->image.plane(param::CylImage::kR) + p.i2.pixels(), p.i2.data.begin());
  p.truth = flow::FlowField::zeros(size, size);
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      double dx, dy;
      displacement(x, y, size, &dx, &dy);
      p.truth.u[static_cast<std::size_t>(y) * size + x] = static_cast<float>(dx);
      p.truth.v[static_cast<std::size_t>(y) * size + x] = static_cast<float>(dy);
    }
  return true;
}

const Pair& pair_of(int size, int source) {
  static std::map<std::pair<int, int>, std::unique_ptr<Pair>> cache;
  auto& slot = cache[{size, source}];
  if (slot) return *slot;
  slot = std::make_unique<Pair>();
  Pair& p = *slot;
  p.size = size;
  p.source = source;
  if (source == 0 || !face_pair(p)) analytic_pair(p);
  quantise(p);
  measure_region(p);
  return p;
}

double epe(const Pair& p, const std::vector<float>& u, const std::vector<float>& v) {
  double s = 0.0;
  long n = 0;
  for (std::size_t i = 0; i < p.measure.size(); ++i)
    if (p.measure[i]) {
      s += std::hypot(u[i] - p.truth.u[i], v[i] - p.truth.v[i]);
      ++n;
    }
  return s / static_cast<double>(n);
}

double epe_cv(const Pair& p, const cv::Mat& flow) {
  std::vector<float> u(p.truth.pixels()), v(p.truth.pixels());
  for (int y = 0; y < p.size; ++y)
    for (int x = 0; x < p.size; ++x) {
      const cv::Vec2f f = flow.at<cv::Vec2f>(y, x);
      u[static_cast<std::size_t>(y) * p.size + x] = f[0];
      v[static_cast<std::size_t>(y) * p.size + x] = f[1];
    }
  return epe(p, u, v);
}

std::map<std::string, double>& epes() {
  static std::map<std::string, double> m;
  return m;
}

void BM_Rmorph(benchmark::State& state, bool quantised) {
  const Pair& p = pair_of(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  flow::FlowSolver solver;  // default options; warmed up before timing, as it is in the learning loop
  flow::FlowField f;
  const param::Image& a = quantised ? p.i1_u8 : p.i1;
  const param::Image& b = quantised ? p.i2_u8 : p.i2;
  if (!solver.compute(a, b, nullptr, &f).ok()) state.SkipWithError("flow failed");  // warm-up, untimed
  for (auto _ : state) {
    const Status s = solver.compute(a, b, nullptr, &f);
    if (!s.ok()) state.SkipWithError(s.message().c_str());
    benchmark::DoNotOptimize(f.u.data());
  }
  const double e = epe(p, f.u, f.v);
  state.counters["epe_px"] = e;
  epes()[std::string(quantised ? "rmorph_u8/" : "rmorph/") + std::to_string(p.size) + "/" + std::to_string(p.source)] = e;
}

void BM_Dis(benchmark::State& state) {
  const Pair& p = pair_of(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  cv::setNumThreads(1);
  cv::Ptr<cv::DISOpticalFlow> dis = cv::DISOpticalFlow::create(cv::DISOpticalFlow::PRESET_MEDIUM);
  cv::Mat flow;
  dis->calc(p.m1, p.m2, flow);  // warm-up, untimed
  for (auto _ : state) {
    dis->calc(p.m1, p.m2, flow);
    benchmark::DoNotOptimize(flow.data);
  }
  const double e = epe_cv(p, flow);
  state.counters["epe_px"] = e;
  epes()["dis_medium/" + std::to_string(p.size) + "/" + std::to_string(p.source)] = e;
}

void BM_Farneback(benchmark::State& state) {
  const Pair& p = pair_of(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  cv::setNumThreads(1);
  cv::Mat flow;
  const int levels = p.size >= 512 ? 4 : 3;
  cv::calcOpticalFlowFarneback(p.m1, p.m2, flow, 0.5, levels, 15, 3, 5, 1.2, 0);  // warm-up, untimed
  for (auto _ : state) {
    // OpenCV's sample parameters (samples/cpp/fback.cpp), one more level at 512².
    cv::calcOpticalFlowFarneback(p.m1, p.m2, flow, 0.5, levels, 15, 3, 5, 1.2, 0);
    benchmark::DoNotOptimize(flow.data);
  }
  const double e = epe_cv(p, flow);
  state.counters["epe_px"] = e;
  epes()["farneback/" + std::to_string(p.size) + "/" + std::to_string(p.source)] = e;
}

// Arguments: size, source (0 analytic head, 1 rasterised synth face).
#define RMORPH_PAIRS ArgsProduct({{256, 512}, {0, 1}})->Unit(benchmark::kMillisecond)
BENCHMARK_CAPTURE(BM_Rmorph, rmorph, false)->RMORPH_PAIRS;
BENCHMARK_CAPTURE(BM_Rmorph, rmorph_u8, true)->RMORPH_PAIRS;
BENCHMARK(BM_Dis)->RMORPH_PAIRS;
BENCHMARK(BM_Farneback)->RMORPH_PAIRS;

/// Keeps the median real time of every benchmark (or its single run when there are no repetitions).
class MedianReporter : public benchmark::ConsoleReporter {
 public:
  std::map<std::string, double> median_ms;
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const Run& r : runs) {
      const std::string key = r.run_name.function_name + "/" + r.run_name.args;
      const bool median = r.run_type == Run::RT_Aggregate && r.aggregate_name == "median";
      if (median || (r.run_type == Run::RT_Iteration && !median_ms.count(key)))
        median_ms[key] = r.GetAdjustedCPUTime();
    }
    ConsoleReporter::ReportRuns(runs);
  }
};

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  MedianReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  std::printf("\nmedian CPU times (ms), ratios to Farneback and DIS medium (same process), EPE (px):\n");
  std::printf("%-12s %5s %6s %10s %10s %10s %8s\n", "method", "size", "source", "median_ms", "/farneback", "/dis",
              "epe_px");
  for (const int source : {0, 1})
    for (const int size : {256, 512}) {
      const std::string s = std::to_string(size) + "/" + std::to_string(source);
      auto t = [&](const std::string& run) {
        const auto it = reporter.median_ms.find(run + "/" + s);
        return it == reporter.median_ms.end() ? NAN : it->second;
      };
      const double far = t("BM_Farneback"), dis = t("BM_Dis");
      const std::pair<const char*, std::string> rows[] = {{"rmorph", "BM_Rmorph/rmorph"},
                                                          {"rmorph_u8", "BM_Rmorph/rmorph_u8"},
                                                          {"dis_medium", "BM_Dis"},
                                                          {"farneback", "BM_Farneback"}};
      for (const auto& [name, run] : rows) {
        const double ms = t(run);
        if (std::isnan(ms)) continue;
        const auto e = epes().find(std::string(name) + "/" + s);
        std::printf("%-12s %5d %6s %10.2f %10.3f %10.3f %8.4f\n", name, size, source == 0 ? "head" : "face", ms,
                    ms / far, ms / dis, e == epes().end() ? NAN : e->second);
      }
    }
  benchmark::Shutdown();
  return 0;
}
