// Mask-aware Gaussian and Laplacian pyramids (Burt & Adelson, "The Laplacian pyramid as a compact image
// code", IEEE Trans. Commun. 31(4), 1983: the 5-tap binomial generating kernel) built by normalised
// convolution (Knutsson & Westin, "Normalized and differential convolution", CVPR 1993), so the covered
// region's boundary — the paper's artificial boundaries, sec. 2.2 and sec. 4 step 5 — adds no edge.
#include "rmorph/flow/pyramid.hpp"

#include <algorithm>
#include <string>

namespace rmorph::flow {
namespace {

constexpr float kBinomial[5] = {1.0f / 16, 4.0f / 16, 6.0f / 16, 4.0f / 16, 1.0f / 16};

void shape_level(PyramidLevel& level, int width, int height, int channels) {
  level.width = width;
  level.height = height;
  level.channels = channels;
  const std::size_t n = level.pixels();
  level.data.resize(n * static_cast<std::size_t>(channels));
  level.grad_x.resize(n * static_cast<std::size_t>(channels));
  level.grad_y.resize(n * static_cast<std::size_t>(channels));
  level.coverage.resize(n);
  level.mask.resize(n);
}

/// Level k + 1 from level k: normalised binomial low-pass sampled at even pixels. `scratch` holds one
/// row of C + 1 accumulators.
void downsample(const PyramidLevel& in, PyramidLevel& out, std::vector<float>& scratch) {
  const int w = in.width, h = in.height, nc = in.channels;
  const int w2 = (w + 1) / 2, h2 = (h + 1) / 2;
  shape_level(out, w2, h2, nc);
  const std::size_t n_in = in.pixels(), n_out = out.pixels();
  scratch.resize(static_cast<std::size_t>(w) * static_cast<std::size_t>(nc + 1));
  float* den = scratch.data();
  for (int j = 0; j < h2; ++j) {
    // Vertical pass over the rows 2j − 2 … 2j + 2 inside the image.
    std::fill(scratch.begin(), scratch.end(), 0.0f);
    float row_norm = 0.0f;
    for (int k = -2; k <= 2; ++k) {
      const int y = 2 * j + k;
      if (y < 0 || y >= h) continue;
      const float b = kBinomial[k + 2];
      row_norm += b;
      const float* cov = in.coverage.data() + static_cast<std::size_t>(y) * w;
      for (int x = 0; x < w; ++x) den[x] += b * cov[x];
      for (int c = 0; c < nc; ++c) {
        const float* d = in.data.data() + c * n_in + static_cast<std::size_t>(y) * w;
        float* num = den + static_cast<std::size_t>(c + 1) * w;
        for (int x = 0; x < w; ++x) num[x] += b * cov[x] * d[x];
      }
    }
    // Horizontal pass at even columns.
    for (int i = 0; i < w2; ++i) {
      float col_norm = 0.0f, dsum = 0.0f;
      const int x_lo = std::max(0, 2 * i - 2), x_hi = std::min(w - 1, 2 * i + 2);
      for (int x = x_lo; x <= x_hi; ++x) {
        const float b = kBinomial[x - 2 * i + 2];
        col_norm += b;
        dsum += b * den[x];
      }
      const std::size_t o = static_cast<std::size_t>(j) * w2 + i;
      const float coverage = dsum / (row_norm * col_norm);
      out.coverage[o] = coverage;
      out.mask[o] = coverage >= 0.5f ? 1 : 0;
      for (int c = 0; c < nc; ++c) {
        const float* num = den + static_cast<std::size_t>(c + 1) * w;
        float nsum = 0.0f;
        for (int x = x_lo; x <= x_hi; ++x) nsum += kBinomial[x - 2 * i + 2] * num[x];
        out.data[c * n_out + o] = dsum > 0.0f ? nsum / dsum : 0.0f;
      }
    }
  }
}

/// In place: G − N(mask·G)/N(mask) at covered pixels, 0 elsewhere (full resolution, separable).
void band_pass(PyramidLevel& level, std::vector<float>& scratch) {
  const int w = level.width, h = level.height, nc = level.channels;
  const std::size_t n = level.pixels();
  // scratch: vertical sums of mask (1 plane) and of mask·G (nc planes).
  scratch.assign(n * static_cast<std::size_t>(nc + 1), 0.0f);
  float* vden = scratch.data();
  for (int y = 0; y < h; ++y) {
    float* dst = vden + static_cast<std::size_t>(y) * w;
    for (int k = -2; k <= 2; ++k) {
      const int yy = y + k;
      if (yy < 0 || yy >= h) continue;
      const float b = kBinomial[k + 2];
      const std::uint8_t* m = level.mask.data() + static_cast<std::size_t>(yy) * w;
      for (int x = 0; x < w; ++x) dst[x] += m[x] ? b : 0.0f;
      for (int c = 0; c < nc; ++c) {
        const float* g = level.data.data() + c * n + static_cast<std::size_t>(yy) * w;
        float* num = vden + (c + 1) * n + static_cast<std::size_t>(y) * w;
        for (int x = 0; x < w; ++x) num[x] += m[x] ? b * g[x] : 0.0f;
      }
    }
  }
  for (int y = 0; y < h; ++y) {
    const float* dr = vden + static_cast<std::size_t>(y) * w;
    for (int x = 0; x < w; ++x) {
      const std::size_t o = static_cast<std::size_t>(y) * w + x;
      if (!level.mask[o]) {
        for (int c = 0; c < nc; ++c) level.data[c * n + o] = 0.0f;
        continue;
      }
      const int x_lo = std::max(0, x - 2), x_hi = std::min(w - 1, x + 2);
      float dsum = 0.0f;
      for (int xx = x_lo; xx <= x_hi; ++xx) dsum += kBinomial[xx - x + 2] * dr[xx];
      for (int c = 0; c < nc; ++c) {
        const float* nr = vden + (c + 1) * n + static_cast<std::size_t>(y) * w;
        float nsum = 0.0f;
        for (int xx = x_lo; xx <= x_hi; ++xx) nsum += kBinomial[xx - x + 2] * nr[xx];
        level.data[c * n + o] -= nsum / dsum;  // dsum ≥ 6/16·6/16: the pixel itself is covered
      }
    }
  }
}

/// Mask-aware differences: central, one-sided, or 0; never across an uncovered pixel.
void gradients(PyramidLevel& level) {
  const int w = level.width, h = level.height;
  const std::size_t n = level.pixels();
  const std::uint8_t* m = level.mask.data();
  for (int c = 0; c < level.channels; ++c) {
    const float* f = level.data.data() + c * n;
    float* gx = level.grad_x.data() + c * n;
    float* gy = level.grad_y.data() + c * n;
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const std::size_t o = static_cast<std::size_t>(y) * w + x;
        if (!m[o]) {
          gx[o] = gy[o] = 0.0f;
          continue;
        }
        const bool l = x > 0 && m[o - 1], r = x + 1 < w && m[o + 1];
        const bool u = y > 0 && m[o - w], d = y + 1 < h && m[o + w];
        gx[o] = l && r ? 0.5f * (f[o + 1] - f[o - 1]) : r ? f[o + 1] - f[o] : l ? f[o] - f[o - 1] : 0.0f;
        gy[o] = u && d ? 0.5f * (f[o + w] - f[o - w]) : d ? f[o + w] - f[o] : u ? f[o] - f[o - w] : 0.0f;
      }
    }
  }
}

}  // namespace

int auto_levels(int width, int height, int min_side) {
  int levels = 1;
  while (true) {
    const int w = (width + 1) / 2, h = (height + 1) / 2;
    if (std::min(w, h) < min_side || (w == width && h == height)) break;
    width = w;
    height = h;
    ++levels;
  }
  return levels;
}

Status build_pyramid(const param::Image& image, int levels, PyramidKind kind, Pyramid* out) {
  if (out == nullptr) return invalid_argument("build_pyramid: no output pyramid");
  if (levels < 1) return invalid_argument("build_pyramid: levels must be at least 1, got " + std::to_string(levels));
  if (image.width < 1 || image.height < 1 || image.channels < 1)
    return invalid_argument("build_pyramid: the image is empty (" + std::to_string(image.width) + "×" +
                            std::to_string(image.height) + "×" + std::to_string(image.channels) + ")");
  const std::size_t n = image.pixels();
  if (image.data.size() != n * static_cast<std::size_t>(image.channels) || image.mask.size() != n)
    return invalid_argument("build_pyramid: the image's data or mask size does not match " +
                            std::to_string(image.width) + "×" + std::to_string(image.height) + "×" +
                            std::to_string(image.channels));
  out->levels.resize(static_cast<std::size_t>(levels));
  PyramidLevel& base = out->levels[0];
  shape_level(base, image.width, image.height, image.channels);
  for (std::size_t i = 0; i < n; ++i) {
    const bool covered = image.mask[i] != 0;
    base.mask[i] = covered ? 1 : 0;
    base.coverage[i] = covered ? 1.0f : 0.0f;
  }
  for (int c = 0; c < image.channels; ++c) {
    const float* src = image.plane(c);
    float* dst = base.data.data() + c * n;
    for (std::size_t i = 0; i < n; ++i) dst[i] = base.mask[i] ? src[i] : 0.0f;  // never read garbage
  }
  for (int k = 1; k < levels; ++k) downsample(out->levels[k - 1], out->levels[k], out->scratch);
  for (PyramidLevel& level : out->levels) {
    if (kind == PyramidKind::kLaplacian) band_pass(level, out->scratch);
    gradients(level);
  }
  return ok_status();
}

}  // namespace rmorph::flow
