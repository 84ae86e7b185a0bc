// Synthetic image pairs with known flow for the [flow] tests: a smooth analytic texture T, I₁(p) = T(p)
// and I₂(q) = T(q − d(q)) for a displacement d given on I₂'s grid, so the true flow on I₁'s grid solves
// v(p) = d(p + v(p)) (fixed-point iteration; exact for a translation).
#pragma once

#include <cmath>
#include <cstdint>
#include <functional>
#include <numbers>
#include <vector>

#include "rmorph/flow/flow.hpp"
#include "rmorph/param/image.hpp"

namespace rmorph::flow::test {

/// splitmix64: the same numbers on every platform (std distributions differ between libstdc++ and libc++).
struct Rand {
  std::uint64_t state;
  explicit Rand(std::uint64_t seed) : state(seed) {}
  double uniform() {  // [0, 1)
    std::uint64_t z = (state += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    z ^= z >> 31;
    return static_cast<double>(z >> 11) * (1.0 / 9007199254740992.0);
  }
};

/// A band-limited texture: 40 plane waves of wavelength 10–60 px in random directions, values ~[-1, 1].
struct Texture {
  struct Wave {
    double kx, ky, phase, amplitude;
  };
  std::vector<Wave> waves;
  explicit Texture(std::uint64_t seed, double min_wavelength = 10.0, double max_wavelength = 60.0) {
    Rand r(seed);
    for (int i = 0; i < 40; ++i) {
      const double lambda = min_wavelength + (max_wavelength - min_wavelength) * r.uniform();
      const double theta = 2 * std::numbers::pi * r.uniform();
      const double k = 2 * std::numbers::pi / lambda;
      waves.push_back({k * std::cos(theta), k * std::sin(theta), 2 * std::numbers::pi * r.uniform(),
                       (0.5 + r.uniform()) / std::sqrt(40.0)});
    }
  }
  [[nodiscard]] double operator()(double x, double y) const {
    double s = 0.0;
    for (const Wave& w : waves) s += w.amplitude * std::sin(w.kx * x + w.ky * y + w.phase);
    return s;
  }
};

using Displacement = std::function<void(double x, double y, double* dx, double* dy)>;
using Channel = std::function<double(double x, double y)>;

/// I₁(p) = f_c(p), I₂(q) = f_c(q − d(q)) for each channel function f_c; full masks.
inline void make_pair(int width, int height, const std::vector<Channel>& channels, const Displacement& d,
                      param::Image* i1, param::Image* i2) {
  const int nc = static_cast<int>(channels.size());
  *i1 = param::Image::zeros(width, height, nc);
  *i2 = param::Image::zeros(width, height, nc);
  std::fill(i1->mask.begin(), i1->mask.end(), 1);
  std::fill(i2->mask.begin(), i2->mask.end(), 1);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      double dx, dy;
      d(x, y, &dx, &dy);
      for (int c = 0; c < nc; ++c) {
        i1->at(c, y, x) = static_cast<float>(channels[c](x, y));
        i2->at(c, y, x) = static_cast<float>(channels[c](x - dx, y - dy));
      }
    }
}

/// The true flow on I₁'s grid: v = d(p + v), by fixed-point iteration (|∇d| < 1 assumed).
inline FlowField true_flow(int width, int height, const Displacement& d) {
  FlowField f = FlowField::zeros(width, height);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      double vx = 0, vy = 0;
      for (int it = 0; it < 60; ++it) d(x + vx, y + vy, &vx, &vy);
      f.u[static_cast<std::size_t>(y) * width + x] = static_cast<float>(vx);
      f.v[static_cast<std::size_t>(y) * width + x] = static_cast<float>(vy);
    }
  return f;
}

/// The "valid interior" over which end-point errors are measured: pixels at least `border` px from the
/// image edge whose 7×7 neighbourhood is covered in I₁ and whose true target p + v(p) has its 7×7
/// neighbourhood (around the nearest pixel) inside I₂ and covered there.
inline std::vector<std::uint8_t> valid_interior(const param::Image& i1, const param::Image& i2,
                                                const FlowField& truth, int border = 8) {
  const int w = i1.width, h = i1.height;
  std::vector<std::uint8_t> in(i1.pixels(), 0);
  auto covered_box = [](const param::Image& im, int cx, int cy) {
    for (int y = cy - 3; y <= cy + 3; ++y)
      for (int x = cx - 3; x <= cx + 3; ++x)
        if (x < 0 || y < 0 || x >= im.width || y >= im.height || !im.covered(y, x)) return false;
    return true;
  };
  for (int y = border; y < h - border; ++y)
    for (int x = border; x < w - border; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * w + x;
      const int tx = static_cast<int>(std::lround(x + truth.u[i])), ty = static_cast<int>(std::lround(y + truth.v[i]));
      in[i] = covered_box(i1, x, y) && covered_box(i2, tx, ty) ? 1 : 0;
    }
  return in;
}

struct Epe {
  double mean = 0.0;
  double max = 0.0;
  long count = 0;
  double valid_fraction = 0.0;  ///< of the interior pixels, the fraction the solver marked valid
};

/// End-point error ‖v − v_true‖ over the pixels flagged in `where` (all of them, valid or not).
inline Epe end_point_error(const FlowField& f, const FlowField& truth, const std::vector<std::uint8_t>& where) {
  Epe e;
  long valid = 0;
  for (std::size_t i = 0; i < where.size(); ++i) {
    if (!where[i]) continue;
    const double d = std::hypot(f.u[i] - truth.u[i], f.v[i] - truth.v[i]);
    e.mean += d;
    e.max = std::max(e.max, d);
    ++e.count;
    valid += f.valid[i];
  }
  if (e.count > 0) {
    e.mean /= static_cast<double>(e.count);
    e.valid_fraction = static_cast<double>(valid) / static_cast<double>(e.count);
  }
  return e;
}

}  // namespace rmorph::flow::test
