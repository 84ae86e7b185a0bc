// Coarse-to-fine multi-channel optical flow over the overlap of two masked images: the paper's sec. 2.2
// (eq. 3, with sec. 4 step 5's "only in the regions where I_i and Î_i overlap"). Method: Bergen &
// Hingorani, "Hierarchical motion-based frame rate conversion", Sarnoff TR 1990, and Bergen, Anandan,
// Hanna & Hingorani, "Hierarchical model-based motion estimation", ECCV 1992 (pyramid, pre-warping by
// the current estimate, local least squares per pixel, iterate per level); the local solve is Lucas &
// Kanade, IJCAI 1981, with a Gaussian window; the linearisation uses the mean of ∇I₁(p) and the warped
// ∇I₂(p + v) (as in the efficient second-order minimisation of Benhimane & Malis, IROS 2004); the window
// is the recursive Gaussian of Young & van Vliet, Signal Processing 44, 1995; holes in the solved set are
// filled by push-pull interpolation (Gortler, Grzeszczuk, Szeliski & Cohen, "The lumigraph", SIGGRAPH 1996).
//
// Per iteration at a level with flow V: for every p covered in I₁ whose warped position q = p + V(p) has
// its four bilinear taps covered in I₂ (the overlap Ω), with e_c = I₂,c(q) − I₁,c(p) and
// g_c = ½(∇I₁,c(p) + ∇I₂,c(q)), the per-pixel sums Σ_c w_c g_c g_cᵀ, Σ_c w_c g_c e_c and [p ∈ Ω] are
// blurred by the Gaussian window G; where G∗[Ω] ≥ min_valid_weight the update solves
// (G∗Σ g gᵀ + λ·G∗[Ω]·I) δ = −G∗Σ g e, and V += δ (then V is optionally smoothed). G runs along each row
// as the row is accumulated, then down blocks of columns, each block solved while it is in cache. Every
// buffer is kept in the solver between calls.
#include "rmorph/flow/flow.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

namespace rmorph::flow {

FlowField FlowField::zeros(int width, int height) {
  FlowField f;
  f.width = width;
  f.height = height;
  const std::size_t n = f.pixels();
  f.u.assign(n, 0.0f);
  f.v.assign(n, 0.0f);
  f.valid.assign(n, 0);
  f.confidence.assign(n, 0.0f);
  return f;
}

Status check_options(const FlowOptions& o, int channels) {
  if (o.levels < 0) return invalid_argument("flow options: levels must be ≥ 0, got " + std::to_string(o.levels));
  if (o.min_level_size < 2)
    return invalid_argument("flow options: min_level_size must be ≥ 2, got " + std::to_string(o.min_level_size));
  if (o.iterations < 1)
    return invalid_argument("flow options: iterations must be ≥ 1, got " + std::to_string(o.iterations));
  if (!(o.window_sigma >= 0.5) || !(o.window_sigma <= 64.0))
    return invalid_argument("flow options: window_sigma must be in [0.5, 64] pixels, got " +
                            std::to_string(o.window_sigma));
  if (!(o.smoothing_sigma == 0.0 || (o.smoothing_sigma >= 0.5 && o.smoothing_sigma <= 64.0)))
    return invalid_argument("flow options: smoothing_sigma must be 0 or in [0.5, 64] pixels, got " +
                            std::to_string(o.smoothing_sigma));
  if (!(o.regularization >= 0.0) || !std::isfinite(o.regularization))
    return invalid_argument("flow options: regularization must be finite and ≥ 0, got " +
                            std::to_string(o.regularization));
  if (!(o.min_valid_weight >= 0.0 && o.min_valid_weight <= 1.0))
    return invalid_argument("flow options: min_valid_weight must be in [0, 1], got " +
                            std::to_string(o.min_valid_weight));
  if (!o.channel_weights.empty()) {
    if (static_cast<int>(o.channel_weights.size()) != channels)
      return invalid_argument("flow options: " + std::to_string(o.channel_weights.size()) +
                              " channel weights for images of " + std::to_string(channels) + " channels");
    bool any = false;
    for (std::size_t c = 0; c < o.channel_weights.size(); ++c) {
      const double w = o.channel_weights[c];
      if (!(w >= 0.0) || !std::isfinite(w))
        return invalid_argument("flow options: channel weight " + std::to_string(c) + " must be finite and ≥ 0, got " +
                                std::to_string(w));
      any = any || w > 0.0;
    }
    if (!any) return invalid_argument("flow options: every channel weight is 0");
  }
  return ok_status();
}

namespace {

constexpr int kAcc = 6;  // per-pixel sums: gxgx, gxgy, gygy, gxe, gye, [p ∈ Ω]
constexpr float kBinomial[5] = {1.0f / 16, 4.0f / 16, 6.0f / 16, 4.0f / 16, 1.0f / 16};

Status check_image(const param::Image& im, const char* name) {
  if (im.width < 2 || im.height < 2 || im.channels < 1)
    return invalid_argument(std::string("flow: ") + name + " is " + std::to_string(im.width) + "×" +
                            std::to_string(im.height) + "×" + std::to_string(im.channels) +
                            "; at least 2×2 pixels and one channel are needed");
  const std::size_t n = im.pixels();
  if (im.data.size() != n * static_cast<std::size_t>(im.channels) || im.mask.size() != n)
    return invalid_argument(std::string("flow: ") + name + "'s data or mask size does not match " +
                            std::to_string(im.width) + "×" + std::to_string(im.height) + "×" +
                            std::to_string(im.channels));
  for (int c = 0; c < im.channels; ++c) {
    const float* p = im.plane(c);
    for (std::size_t i = 0; i < n; ++i) {
      if (im.mask[i] && !std::isfinite(p[i]))
        return invalid_data(std::string("flow: ") + name + " channel " + std::to_string(c) + " pixel (" +
                            std::to_string(i % static_cast<std::size_t>(im.width)) + ", " +
                            std::to_string(i / static_cast<std::size_t>(im.width)) +
                            ") is covered but not finite");
    }
  }
  return ok_status();
}

/// Binomial low-pass of one plane sampled at even pixels (normalised at the borders), times `scale`.
void downsample_plane(const float* in, int w, int h, float scale, float* out, std::vector<float>& row) {
  const int w2 = (w + 1) / 2, h2 = (h + 1) / 2;
  row.resize(static_cast<std::size_t>(w));
  for (int j = 0; j < h2; ++j) {
    std::fill(row.begin(), row.end(), 0.0f);
    float rn = 0.0f;
    for (int k = -2; k <= 2; ++k) {
      const int y = 2 * j + k;
      if (y < 0 || y >= h) continue;
      const float b = kBinomial[k + 2];
      rn += b;
      const float* src = in + static_cast<std::size_t>(y) * w;
      for (int x = 0; x < w; ++x) row[x] += b * src[x];
    }
    for (int i = 0; i < w2; ++i) {
      float s = 0.0f, cn = 0.0f;
      for (int x = std::max(0, 2 * i - 2); x <= std::min(w - 1, 2 * i + 2); ++x) {
        s += kBinomial[x - 2 * i + 2] * row[x];
        cn += kBinomial[x - 2 * i + 2];
      }
      out[static_cast<std::size_t>(j) * w2 + i] = scale * s / (rn * cn);
    }
  }
}

/// Bilinear sample of a w × h plane at (x, y), clamped to the image.
inline float sample_clamped(const float* p, int w, int h, float x, float y) {
  x = std::clamp(x, 0.0f, static_cast<float>(w - 1));
  y = std::clamp(y, 0.0f, static_cast<float>(h - 1));
  const int x0 = std::min(static_cast<int>(x), std::max(w - 2, 0));
  const int y0 = std::min(static_cast<int>(y), std::max(h - 2, 0));
  const int x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
  const float ax = x - static_cast<float>(x0), ay = y - static_cast<float>(y0);
  const float* r0 = p + static_cast<std::size_t>(y0) * w;
  const float* r1 = p + static_cast<std::size_t>(y1) * w;
  return (1 - ay) * ((1 - ax) * r0[x0] + ax * r0[x1]) + ay * ((1 - ax) * r1[x0] + ax * r1[x1]);
}

/// Third-order recursive Gaussian (Young & van Vliet, "Recursive implementation of the Gaussian filter",
/// Signal Processing 44, 1995): a causal then an anti-causal pass, 8 multiply-adds per value and
/// dimension whatever σ is. y[n] = B·x[n] + c₁y[n∓1] + c₂y[n∓2] + c₃y[n∓3].
struct RecursiveGaussian {
  float b = 1.0f, c1 = 0.0f, c2 = 0.0f, c3 = 0.0f;
  explicit RecursiveGaussian(double sigma = 1.0) {
    const double q = sigma >= 2.5 ? 0.98711 * sigma - 0.96330 : 3.97156 - 4.14554 * std::sqrt(1.0 - 0.26891 * sigma);
    const double b0 = 1.57825 + 2.44413 * q + 1.4281 * q * q + 0.422205 * q * q * q;
    const double b1 = 2.44413 * q + 2.85619 * q * q + 1.26661 * q * q * q;
    const double b2 = -(1.4281 * q * q + 1.26661 * q * q * q);
    const double b3 = 0.422205 * q * q * q;
    c1 = static_cast<float>(b1 / b0);
    c2 = static_cast<float>(b2 / b0);
    c3 = static_cast<float>(b3 / b0);
    b = static_cast<float>(1.0 - (b1 + b2 + b3) / b0);
  }
};

/// One recursive Gaussian step: r = B·x + c₁s₁ + c₂s₂ + c₃s₃, shifting the state.
inline float iir_step(const RecursiveGaussian& g, float x, float& s1, float& s2, float& s3) {
  const float r = g.b * x + g.c1 * s1 + g.c2 * s2 + g.c3 * s3;
  s3 = s2;
  s2 = s1;
  s1 = r;
  return r;
}

/// Blurs one row of w pixels × nc interleaved channels in place, values outside the row taken as 0. The
/// causal pass starts exactly (zero history); the anti-causal one starts `pad` samples past the end,
/// after the causal response has run on over the zeros there, so the far end is treated like the near
/// one. `tail` is working memory.
template <int nc>
void iir_row(float* row, int w, const RecursiveGaussian& g, int pad, std::vector<float>& tail) {
  tail.resize(static_cast<std::size_t>(pad) * nc);
  float s1[nc] = {}, s2[nc] = {}, s3[nc] = {};
  for (int x = 0; x < w; ++x)
    for (int k = 0; k < nc; ++k) row[x * nc + k] = iir_step(g, row[x * nc + k], s1[k], s2[k], s3[k]);
  for (int x = 0; x < pad; ++x)
    for (int k = 0; k < nc; ++k) tail[static_cast<std::size_t>(x) * nc + k] = iir_step(g, 0.0f, s1[k], s2[k], s3[k]) ;
  for (int k = 0; k < nc; ++k) s1[k] = s2[k] = s3[k] = 0.0f;
  for (int x = pad - 1; x >= 0; --x)
    for (int k = 0; k < nc; ++k) iir_step(g, tail[static_cast<std::size_t>(x) * nc + k], s1[k], s2[k], s3[k]);
  for (int x = w - 1; x >= 0; --x)
    for (int k = 0; k < nc; ++k) row[x * nc + k] = iir_step(g, row[x * nc + k], s1[k], s2[k], s3[k]);
}

/// iir_row for the solver's 6 sums, with two 4-lane vectors (sums 0–3 and 2–5; the overlap is computed
/// twice, identically): the six recursions run side by side instead of one after another.
void iir_row6(float* row, int w, const RecursiveGaussian& g, int pad, std::vector<float>& tail) {
  typedef float v4 __attribute__((vector_size(16)));
  auto load = [](const float* p) {
    v4 v;
    std::memcpy(&v, p, sizeof v);
    return v;
  };
  auto store = [](float* p, v4 v) { std::memcpy(p, &v, sizeof v); };
  const float b = g.b, c1 = g.c1, c2 = g.c2, c3 = g.c3;
  tail.resize(static_cast<std::size_t>(pad) * 8);
  v4 a1 = {}, a2 = {}, a3 = {}, d1 = {}, d2 = {}, d3 = {};
  for (int x = 0; x < w; ++x) {
    float* p = row + static_cast<std::size_t>(x) * 6;
    const v4 ra = b * load(p) + c1 * a1 + c2 * a2 + c3 * a3;
    const v4 rd = b * load(p + 2) + c1 * d1 + c2 * d2 + c3 * d3;
    a3 = a2, a2 = a1, a1 = ra;
    d3 = d2, d2 = d1, d1 = rd;
    store(p, ra);
    store(p + 2, rd);
  }
  for (int x = 0; x < pad; ++x) {
    const v4 ra = c1 * a1 + c2 * a2 + c3 * a3;
    const v4 rd = c1 * d1 + c2 * d2 + c3 * d3;
    a3 = a2, a2 = a1, a1 = ra;
    d3 = d2, d2 = d1, d1 = rd;
    store(tail.data() + 8 * static_cast<std::size_t>(x), ra);
    store(tail.data() + 8 * static_cast<std::size_t>(x) + 4, rd);
  }
  a1 = a2 = a3 = d1 = d2 = d3 = v4{};
  for (int x = pad - 1; x >= 0; --x) {
    const v4 ra = b * load(tail.data() + 8 * static_cast<std::size_t>(x)) + c1 * a1 + c2 * a2 + c3 * a3;
    const v4 rd = b * load(tail.data() + 8 * static_cast<std::size_t>(x) + 4) + c1 * d1 + c2 * d2 + c3 * d3;
    a3 = a2, a2 = a1, a1 = ra;
    d3 = d2, d2 = d1, d1 = rd;
  }
  for (int x = w - 1; x >= 0; --x) {
    float* p = row + static_cast<std::size_t>(x) * 6;
    const v4 ra = b * load(p) + c1 * a1 + c2 * a2 + c3 * a3;
    const v4 rd = b * load(p + 2) + c1 * d1 + c2 * d2 + c3 * d3;
    a3 = a2, a2 = a1, a1 = ra;
    d3 = d2, d2 = d1, d1 = rd;
    store(p, ra);
    store(p + 2, rd);
  }
}

/// Blurs along y, in place, `count` floats of each of h rows `stride` floats apart (a block of columns),
/// with the same boundary handling as iir_row; whole row segments at a time, so it vectorises.
void iir_columns(float* data, std::size_t stride, std::size_t count, int h, const RecursiveGaussian& g, int pad,
                 std::vector<float>& tail) {
  tail.assign(static_cast<std::size_t>(pad) * count, 0.0f);
  auto row = [&](int y) -> float* {
    return y < h ? data + static_cast<std::size_t>(y) * stride : tail.data() + static_cast<std::size_t>(y - h) * count;
  };
  const float b = g.b, c1 = g.c1, c2 = g.c2, c3 = g.c3;
  const int end = h + pad;
  for (int y = 0; y < end; ++y) {
    float* o = row(y);
    const float xs = y < h ? b : 0.0f;  // the tail rows' input is 0 (they were zeroed)
    if (y >= 3) {
      const float *p1 = row(y - 1), *p2 = row(y - 2), *p3 = row(y - 3);
      for (std::size_t i = 0; i < count; ++i) o[i] = xs * o[i] + c1 * p1[i] + c2 * p2[i] + c3 * p3[i];
    } else {
      const float* p1 = y >= 1 ? row(y - 1) : nullptr;
      const float* p2 = y >= 2 ? row(y - 2) : nullptr;
      for (std::size_t i = 0; i < count; ++i)
        o[i] = xs * o[i] + (p1 ? c1 * p1[i] : 0.0f) + (p2 ? c2 * p2[i] : 0.0f);
    }
  }
  for (int y = end - 1; y >= 0; --y) {
    float* o = row(y);
    if (y + 3 < end) {
      const float *n1 = row(y + 1), *n2 = row(y + 2), *n3 = row(y + 3);
      for (std::size_t i = 0; i < count; ++i) o[i] = b * o[i] + c1 * n1[i] + c2 * n2[i] + c3 * n3[i];
    } else {
      const float* n1 = y + 1 < end ? row(y + 1) : nullptr;
      const float* n2 = y + 2 < end ? row(y + 2) : nullptr;
      for (std::size_t i = 0; i < count; ++i)
        o[i] = b * o[i] + (n1 ? c1 * n1[i] : 0.0f) + (n2 ? c2 * n2[i] : 0.0f);
    }
  }
}

/// Columns per block of iir_columns in the solver: 64 pixels × 6 sums × all rows stay in cache between
/// the two vertical passes and the solve.
constexpr int kBlock = 64;

}  // namespace

struct FlowSolver::Impl {
  FlowOptions options;
  Pyramid pyr1, pyr2;
  std::vector<std::vector<float>> pack1, pack2;    // per level: [f, ∂x f, ∂y f] × active channel, per pixel
  std::vector<std::vector<float>> init_u, init_v;  // pyramid of the initial flow (when given)
  std::vector<int> active;                         // channels with w_c > 0
  std::vector<float> root_w;                       // √w_c of the active channels
  std::vector<float> fu, fv, cu, cv;               // flow at the current level, and at the coarser one
  std::vector<float> acc;
  RecursiveGaussian window, smoothing;
  int window_pad = 0, smoothing_pad = 0;
  std::vector<float> tail;
  std::vector<std::uint8_t> overlap, solved;
  std::vector<float> du, dv, conf;
  std::vector<std::vector<float>> pp_u, pp_v, pp_w;  // push-pull pyramid
  std::vector<int> pp_ws, pp_hs;                     // its level sizes
  std::vector<float> scratch;

  void pack_level(int l);
  /// Per-pixel sums (kGradients) or only the overlap flags; returns Σ_Ω Σ_c w_c e_c², |Ω| and Σ_Ω tr.
  template <bool kGradients>
  double accumulate(int l, long* count, double* trace);
  long solve(int w, int h, double lambda, bool want_confidence);
  void push_pull(int w, int h);
};

void FlowSolver::Impl::pack_level(int l) {
  const int k_active = static_cast<int>(active.size());
  const std::size_t stride = 3 * static_cast<std::size_t>(k_active);
  for (int which = 0; which < 2; ++which) {
    const PyramidLevel& lev = (which == 0 ? pyr1 : pyr2).levels[l];
    std::vector<float>& pack = (which == 0 ? pack1 : pack2)[l];
    const std::size_t n = lev.pixels();
    pack.resize(n * stride);
    for (int k = 0; k < k_active; ++k) {
      const std::size_t off = static_cast<std::size_t>(active[k]) * n;
      const float s = root_w[k];
      const float* f = lev.data.data() + off;
      const float* gx = lev.grad_x.data() + off;
      const float* gy = lev.grad_y.data() + off;
      float* dst = pack.data() + 3 * static_cast<std::size_t>(k);
      for (std::size_t i = 0; i < n; ++i) {
        dst[i * stride] = s * f[i];
        dst[i * stride + 1] = s * gx[i];
        dst[i * stride + 2] = s * gy[i];
      }
    }
  }
}

template <bool kGradients>
double FlowSolver::Impl::accumulate(int l, long* count, double* trace) {
  const PyramidLevel& l1 = pyr1.levels[l];
  const PyramidLevel& l2 = pyr2.levels[l];
  const int w = l1.width, h = l1.height;
  const int k_active = static_cast<int>(active.size());
  const std::size_t stride = 3 * static_cast<std::size_t>(k_active);
  const float* p1 = pack1[l].data();
  const float* p2 = pack2[l].data();
  const std::uint8_t* m1 = l1.mask.data();
  const std::uint8_t* m2 = l2.mask.data();
  const float xmax = static_cast<float>(w - 1), ymax = static_cast<float>(h - 1);
  double energy = 0.0, tr = 0.0;
  long n_ok = 0;
  for (int y = 0; y < h; ++y) {
    double row_energy = 0.0, row_tr = 0.0;
    for (int x = 0; x < w; ++x) {
      const std::size_t o = static_cast<std::size_t>(y) * w + x;
      float* a = acc.data() + kAcc * o;
      const float qx = static_cast<float>(x) + fu[o], qy = static_cast<float>(y) + fv[o];
      bool inside = m1[o] && qx >= 0.0f && qx <= xmax && qy >= 0.0f && qy <= ymax;  // false for NaN too
      const int x0 = inside ? std::min(static_cast<int>(qx), w - 2) : 0;
      const int y0 = inside ? std::min(static_cast<int>(qy), h - 2) : 0;
      const std::size_t i00 = static_cast<std::size_t>(y0) * w + x0;
      inside = inside && m2[i00] && m2[i00 + 1] && m2[i00 + w] && m2[i00 + w + 1];
      overlap[o] = inside ? 1 : 0;
      if (!inside) {
        if constexpr (kGradients) std::fill(a, a + kAcc, 0.0f);
        continue;
      }
      ++n_ok;
      const float ax = qx - static_cast<float>(x0), ay = qy - static_cast<float>(y0);
      const float w00 = (1 - ax) * (1 - ay), w10 = ax * (1 - ay), w01 = (1 - ax) * ay, w11 = ax * ay;
      const float* t00 = p2 + i00 * stride;
      const float* t10 = t00 + stride;
      const float* t01 = t00 + static_cast<std::size_t>(w) * stride;
      const float* t11 = t01 + stride;
      const float* s = p1 + o * stride;
      float see = 0, sxx = 0, sxy = 0, syy = 0, sxe = 0, sye = 0;
      for (std::size_t j = 0; j < stride; j += 3) {
        const float e = w00 * t00[j] + w10 * t10[j] + w01 * t01[j] + w11 * t11[j] - s[j];
        see += e * e;
        if constexpr (kGradients) {
          const float gx = 0.5f * (s[j + 1] + w00 * t00[j + 1] + w10 * t10[j + 1] + w01 * t01[j + 1] + w11 * t11[j + 1]);
          const float gy = 0.5f * (s[j + 2] + w00 * t00[j + 2] + w10 * t10[j + 2] + w01 * t01[j + 2] + w11 * t11[j + 2]);
          sxx += gx * gx;
          sxy += gx * gy;
          syy += gy * gy;
          sxe += gx * e;
          sye += gy * e;
        }
      }
      row_energy += see;
      if constexpr (kGradients) {
        a[0] = sxx;
        a[1] = sxy;
        a[2] = syy;
        a[3] = sxe;
        a[4] = sye;
        a[5] = 1.0f;
        row_tr += static_cast<double>(sxx) + syy;
      }
    }
    if constexpr (kGradients) iir_row6(acc.data() + static_cast<std::size_t>(y) * w * kAcc, w, window, window_pad, tail);
    energy += row_energy;
    tr += row_tr;
  }
  *count = n_ok;
  if (trace != nullptr) *trace = tr;
  return energy;
}

long FlowSolver::Impl::solve(int w, int h, double lambda, bool want_confidence) {
  // The rows of `acc` are already blurred along x (accumulate); blur each block of columns along y and
  // solve its pixels while the block is in cache.
  const float min_w = static_cast<float>(options.min_valid_weight);
  const std::size_t rs = static_cast<std::size_t>(w) * kAcc;
  long n_solved = 0;
  for (int bx = 0; bx < w; bx += kBlock) {
    const int bw = std::min(kBlock, w - bx);
    iir_columns(acc.data() + static_cast<std::size_t>(bx) * kAcc, rs, static_cast<std::size_t>(bw) * kAcc, h, window,
                window_pad, tail);
    for (int y = 0; y < h; ++y)
      for (int x = bx; x < bx + bw; ++x) {
        const std::size_t o = static_cast<std::size_t>(y) * w + x;
        const float* b = acc.data() + kAcc * o;
        const double wsum = b[5];
        du[o] = dv[o] = 0.0f;
        conf[o] = 0.0f;
        solved[o] = 0;
        if (!(wsum > 0.0) || wsum < min_w) continue;
        const double a11 = b[0] + lambda * wsum, a12 = b[1], a22 = b[2] + lambda * wsum;
        const double det = a11 * a22 - a12 * a12;
        if (!(det > 1e-30 * (a11 + a22) * (a11 + a22)) || !(a11 + a22 > 0.0)) continue;
        du[o] = static_cast<float>((-a22 * b[3] + a12 * b[4]) / det);
        dv[o] = static_cast<float>((a12 * b[3] - a11 * b[4]) / det);
        solved[o] = 1;
        ++n_solved;
        if (!want_confidence) continue;
        // Smaller eigenvalue of the normalised tensor (b0 b1; b1 b2) / wsum.
        const double t = 0.5 * (b[0] + b[2]) / wsum, d = 0.5 * (b[0] - b[2]) / wsum, off = b[1] / wsum;
        const double lmin = std::max(0.0, t - std::sqrt(d * d + off * off));
        conf[o] = static_cast<float>(lambda > 0.0 ? lmin / (lmin + lambda) : (lmin > 0.0 ? 1.0 : 0.0));
      }
  }
  return n_solved;
}

void FlowSolver::Impl::push_pull(int w, int h) {
  // Pull: 2×2 weighted means until every pixel of a level carries some weight; push: fill each finer
  // level's unweighted part from the coarser one (bilinear). Only unsolved pixels change at level 0.
  int depth = 1;
  std::size_t n = static_cast<std::size_t>(w) * h;
  if (pp_u.empty()) pp_u.resize(1), pp_v.resize(1), pp_w.resize(1);
  pp_u[0].assign(du.begin(), du.begin() + static_cast<std::ptrdiff_t>(n));
  pp_v[0].assign(dv.begin(), dv.begin() + static_cast<std::ptrdiff_t>(n));
  pp_w[0].resize(n);
  for (std::size_t i = 0; i < n; ++i) pp_w[0][i] = solved[i] ? 1.0f : 0.0f;
  std::vector<int>& ws = pp_ws;
  std::vector<int>& hs = pp_hs;
  ws.assign(1, w);
  hs.assign(1, h);
  int cw = w, ch = h;
  while (true) {
    const std::vector<float>& wt = pp_w[depth - 1];
    bool complete = true;
    for (std::size_t i = 0; i < static_cast<std::size_t>(cw) * ch; ++i) complete = complete && wt[i] > 0.0f;
    if (complete || (cw == 1 && ch == 1)) break;
    const int nw = (cw + 1) / 2, nh = (ch + 1) / 2;
    if (static_cast<int>(pp_u.size()) <= depth) pp_u.resize(depth + 1), pp_v.resize(depth + 1), pp_w.resize(depth + 1);
    std::vector<float>&u2 = pp_u[depth], &v2 = pp_v[depth], &w2 = pp_w[depth];
    const std::size_t n2 = static_cast<std::size_t>(nw) * nh;
    u2.resize(n2);
    v2.resize(n2);
    w2.resize(n2);
    const std::vector<float>&u1 = pp_u[depth - 1], &v1 = pp_v[depth - 1], &w1 = pp_w[depth - 1];
    for (int y = 0; y < nh; ++y)
      for (int x = 0; x < nw; ++x) {
        double su = 0, sv = 0, sw = 0;
        for (int yy = 2 * y; yy <= std::min(2 * y + 1, ch - 1); ++yy)
          for (int xx = 2 * x; xx <= std::min(2 * x + 1, cw - 1); ++xx) {
            const std::size_t i = static_cast<std::size_t>(yy) * cw + xx;
            su += w1[i] * u1[i];
            sv += w1[i] * v1[i];
            sw += w1[i];
          }
        const std::size_t o = static_cast<std::size_t>(y) * nw + x;
        u2[o] = sw > 0 ? static_cast<float>(su / sw) : 0.0f;
        v2[o] = sw > 0 ? static_cast<float>(sv / sw) : 0.0f;
        w2[o] = static_cast<float>(std::min(1.0, sw));
      }
    cw = nw;
    ch = nh;
    ws.push_back(cw);
    hs.push_back(ch);
    ++depth;
  }
  for (int d = depth - 2; d >= 0; --d) {
    const int fw = ws[d], fh = hs[d], gw = ws[d + 1], gh = hs[d + 1];
    std::vector<float>&u1 = pp_u[d], &v1 = pp_v[d], &w1 = pp_w[d];
    for (int y = 0; y < fh; ++y)
      for (int x = 0; x < fw; ++x) {
        const std::size_t i = static_cast<std::size_t>(y) * fw + x;
        const float wt = w1[i];
        if (wt >= 1.0f) continue;
        const float gx = 0.5f * (static_cast<float>(x) - 0.5f), gy = 0.5f * (static_cast<float>(y) - 0.5f);
        const float cu_ = sample_clamped(pp_u[d + 1].data(), gw, gh, gx, gy);
        const float cv_ = sample_clamped(pp_v[d + 1].data(), gw, gh, gx, gy);
        u1[i] = wt * u1[i] + (1 - wt) * cu_;
        v1[i] = wt * v1[i] + (1 - wt) * cv_;
      }
  }
  for (std::size_t i = 0; i < n; ++i)
    if (!solved[i]) {
      du[i] = pp_u[0][i];
      dv[i] = pp_v[0][i];
    }
}

FlowSolver::FlowSolver(FlowOptions options) : impl_(std::make_unique<Impl>()) {
  impl_->options = std::move(options);
}
FlowSolver::~FlowSolver() = default;
FlowSolver::FlowSolver(FlowSolver&&) noexcept = default;
FlowSolver& FlowSolver::operator=(FlowSolver&&) noexcept = default;
const FlowOptions& FlowSolver::options() const { return impl_->options; }
void FlowSolver::set_options(FlowOptions options) { impl_->options = std::move(options); }

Status FlowSolver::compute(const param::Image& image1, const param::Image& image2, const FlowField* initial,
                           FlowField* out, FlowReport* report, ProgressSink* progress,
                           const CancelToken* cancel) {
  Impl& s = *impl_;
  const FlowOptions& opt = s.options;
  if (out == nullptr) return invalid_argument("flow: no output flow field");
  RMORPH_RETURN_IF_ERROR(check_image(image1, "image 1"));
  RMORPH_RETURN_IF_ERROR(check_image(image2, "image 2"));
  if (image1.width != image2.width || image1.height != image2.height || image1.channels != image2.channels)
    return invalid_argument("flow: image 1 is " + std::to_string(image1.width) + "×" +
                            std::to_string(image1.height) + "×" + std::to_string(image1.channels) +
                            " but image 2 is " + std::to_string(image2.width) + "×" +
                            std::to_string(image2.height) + "×" + std::to_string(image2.channels));
  RMORPH_RETURN_IF_ERROR(check_options(opt, image1.channels));
  const int width = image1.width, height = image1.height;
  const std::size_t n0 = image1.pixels();
  if (initial != nullptr) {
    if (initial->width != width || initial->height != height || initial->u.size() != n0 || initial->v.size() != n0)
      return invalid_argument("flow: the initial flow is " + std::to_string(initial->width) + "×" +
                              std::to_string(initial->height) + " but the images are " + std::to_string(width) +
                              "×" + std::to_string(height));
    for (std::size_t i = 0; i < n0; ++i)
      if (!std::isfinite(initial->u[i]) || !std::isfinite(initial->v[i]))
        return invalid_data("flow: the initial flow at pixel (" + std::to_string(i % width) + ", " +
                            std::to_string(i / width) + ") is not finite");
  }

  // Channels and their weights (folded into the packed features as √w_c).
  s.active.clear();
  s.root_w.clear();
  for (int c = 0; c < image1.channels; ++c) {
    const double wc = opt.channel_weights.empty() ? 1.0 : opt.channel_weights[c];
    if (wc > 0.0) {
      s.active.push_back(c);
      s.root_w.push_back(static_cast<float>(std::sqrt(wc)));
    }
  }
  const int max_levels = auto_levels(width, height, 2);
  const int levels = opt.levels == 0 ? auto_levels(width, height, opt.min_level_size)
                                     : std::min(opt.levels, max_levels);
  RMORPH_RETURN_IF_ERROR(build_pyramid(image1, levels, opt.pyramid, &s.pyr1));
  RMORPH_RETURN_IF_ERROR(build_pyramid(image2, levels, opt.pyramid, &s.pyr2));
  s.pack1.resize(levels);
  s.pack2.resize(levels);
  for (int l = 0; l < levels; ++l) s.pack_level(l);

  s.window = RecursiveGaussian(opt.window_sigma);
  s.window_pad = static_cast<int>(std::ceil(4.0 * opt.window_sigma));
  const double smooth_sigma = opt.smoothing_sigma;
  if (smooth_sigma > 0) {
    s.smoothing = RecursiveGaussian(smooth_sigma);
    s.smoothing_pad = static_cast<int>(std::ceil(4.0 * smooth_sigma));
  }

  // Buffers at full size (every level fits in them).
  s.fu.resize(n0);
  s.fv.resize(n0);
  s.cu.resize(n0);
  s.cv.resize(n0);
  s.acc.resize(n0 * kAcc);
  s.overlap.resize(n0);
  s.solved.resize(n0);
  s.du.resize(n0);
  s.dv.resize(n0);
  s.conf.resize(n0);
  const bool has_initial = initial != nullptr;
  if (has_initial) {
    s.init_u.resize(levels);
    s.init_v.resize(levels);
    s.init_u[0].assign(initial->u.begin(), initial->u.end());
    s.init_v[0].assign(initial->v.begin(), initial->v.end());
    for (int l = 1; l < levels; ++l) {
      const PyramidLevel& fine = s.pyr1.levels[l - 1];
      s.init_u[l].resize(s.pyr1.levels[l].pixels());
      s.init_v[l].resize(s.pyr1.levels[l].pixels());
      downsample_plane(s.init_u[l - 1].data(), fine.width, fine.height, 0.5f, s.init_u[l].data(), s.scratch);
      downsample_plane(s.init_v[l - 1].data(), fine.width, fine.height, 0.5f, s.init_v[l].data(), s.scratch);
    }
  }

  double total_work = 0.0, done_work = 0.0;
  for (int l = 0; l < levels; ++l) total_work += static_cast<double>(s.pyr1.levels[l].pixels());
  if (report != nullptr) report->levels.clear();

  for (int l = levels - 1; l >= 0; --l) {
    if (is_cancelled(cancel)) return cancelled("flow: cancelled at pyramid level " + std::to_string(l));
    const PyramidLevel& lev = s.pyr1.levels[l];
    const int w = lev.width, h = lev.height;
    const std::size_t n = lev.pixels();
    // The flow this level starts from: the initial flow's level plus the coarser level's refinement of
    // it, upsampled (×2 in position and in length).
    if (l == levels - 1) {
      for (std::size_t i = 0; i < n; ++i) {
        s.fu[i] = has_initial ? s.init_u[l][i] : 0.0f;
        s.fv[i] = has_initial ? s.init_v[l][i] : 0.0f;
      }
    } else {
      const PyramidLevel& coarse = s.pyr1.levels[l + 1];
      const std::size_t nc = coarse.pixels();
      for (std::size_t i = 0; i < nc; ++i) {
        s.cu[i] = s.fu[i] - (has_initial ? s.init_u[l + 1][i] : 0.0f);
        s.cv[i] = s.fv[i] - (has_initial ? s.init_v[l + 1][i] : 0.0f);
      }
      // Fine (x, y) sits at coarse (x/2, y/2): even coordinates on a coarse pixel, odd ones half-way.
      const int cw = coarse.width, ch = coarse.height;
      for (int y = 0; y < h; ++y) {
        const int y0 = y / 2, y1 = std::min(y0 + (y & 1), ch - 1);
        const float* u0 = s.cu.data() + static_cast<std::size_t>(y0) * cw;
        const float* u1 = s.cu.data() + static_cast<std::size_t>(y1) * cw;
        const float* v0 = s.cv.data() + static_cast<std::size_t>(y0) * cw;
        const float* v1 = s.cv.data() + static_cast<std::size_t>(y1) * cw;
        float* fu = s.fu.data() + static_cast<std::size_t>(y) * w;
        float* fv = s.fv.data() + static_cast<std::size_t>(y) * w;
        for (int x = 0; x < w; ++x) {
          const int x0 = x / 2, x1 = std::min(x0 + (x & 1), cw - 1);
          fu[x] = 0.5f * (u0[x0] + u0[x1] + u1[x0] + u1[x1]);  // 2 × the bilinear mean of ≤ 4 samples
          fv[x] = 0.5f * (v0[x0] + v0[x1] + v1[x0] + v1[x1]);
        }
        if (has_initial) {
          const float* iu = s.init_u[l].data() + static_cast<std::size_t>(y) * w;
          const float* iv = s.init_v[l].data() + static_cast<std::size_t>(y) * w;
          for (int x = 0; x < w; ++x) {
            fu[x] += iu[x];
            fv[x] += iv[x];
          }
        }
      }
    }

    LevelReport lr;
    lr.level = l;
    lr.width = w;
    lr.height = h;
    lr.iterations = opt.iterations;
    long n_solved = 0;
    for (int it = 0; it < opt.iterations; ++it) {
      long n_ok = 0;
      double trace = 0.0;
      const double energy = s.accumulate<true>(l, &n_ok, &trace);
      if (it == 0) lr.energy_before = n_ok > 0 ? energy / static_cast<double>(n_ok) : 0.0;
      if (n_ok == 0) {  // no overlap: nothing to solve from
        n_solved = 0;
        std::fill(s.solved.begin(), s.solved.begin() + static_cast<std::ptrdiff_t>(n), 0);
        std::fill(s.conf.begin(), s.conf.begin() + static_cast<std::ptrdiff_t>(n), 0.0f);
        break;
      }
      const double lambda = opt.regularization * 0.5 * trace / static_cast<double>(n_ok);
      n_solved = s.solve(w, h, lambda, l == 0 && it + 1 == opt.iterations);
      if (n_solved == 0) break;
      if (static_cast<std::size_t>(n_solved) < n) s.push_pull(w, h);
      for (std::size_t i = 0; i < n; ++i) {
        s.fu[i] += s.du[i];
        s.fv[i] += s.dv[i];
      }
      if (smooth_sigma > 0) {  // smoothing of the flow, normalised (the window is cut at the image edge)
        for (std::size_t i = 0; i < n; ++i) {
          s.acc[3 * i] = s.fu[i];
          s.acc[3 * i + 1] = s.fv[i];
          s.acc[3 * i + 2] = 1.0f;
        }
        for (int y = 0; y < h; ++y)
          iir_row<3>(s.acc.data() + static_cast<std::size_t>(y) * w * 3, w, s.smoothing, s.smoothing_pad, s.tail);
        iir_columns(s.acc.data(), static_cast<std::size_t>(w) * 3, static_cast<std::size_t>(w) * 3, h, s.smoothing,
                    s.smoothing_pad, s.tail);
        for (std::size_t i = 0; i < n; ++i) {
          s.fu[i] = s.acc[3 * i] / s.acc[3 * i + 2];
          s.fv[i] = s.acc[3 * i + 1] / s.acc[3 * i + 2];
        }
      }
    }
    if (l > 0 && report == nullptr) {  // the final evaluation only feeds the report and `valid`
      done_work += static_cast<double>(n);
      report_progress(progress, "flow", done_work / total_work, "level " + std::to_string(l));
      continue;
    }
    long n_ok = 0;
    const double energy = s.accumulate<false>(l, &n_ok, nullptr);
    lr.energy_after = n_ok > 0 ? energy / static_cast<double>(n_ok) : 0.0;
    long covered = 0;
    for (std::size_t i = 0; i < n; ++i) covered += lev.mask[i];
    lr.valid_fraction = covered > 0 ? static_cast<double>(n_ok) / static_cast<double>(covered) : 0.0;
    lr.solved_fraction = static_cast<double>(n_solved) / static_cast<double>(n);
    if (report != nullptr) report->levels.push_back(lr);
    done_work += static_cast<double>(n);
    report_progress(progress, "flow", done_work / total_work, "level " + std::to_string(l));
  }

  out->width = width;
  out->height = height;
  out->u.assign(s.fu.begin(), s.fu.begin() + static_cast<std::ptrdiff_t>(n0));
  out->v.assign(s.fv.begin(), s.fv.begin() + static_cast<std::ptrdiff_t>(n0));
  out->valid.resize(n0);
  out->confidence.resize(n0);
  for (std::size_t i = 0; i < n0; ++i) {
    const bool ok = s.overlap[i] && s.solved[i];
    out->valid[i] = ok ? 1 : 0;
    out->confidence[i] = ok ? s.conf[i] : 0.0f;
  }
  return ok_status();
}

StatusOr<FlowField> compute_flow(const param::Image& image1, const param::Image& image2, const FlowOptions& options,
                                 const FlowField* initial, FlowReport* report, ProgressSink* progress,
                                 const CancelToken* cancel) {
  FlowSolver solver(options);
  FlowField out;
  RMORPH_RETURN_IF_ERROR(solver.compute(image1, image2, initial, &out, report, progress, cancel));
  return out;
}

}  // namespace rmorph::flow
