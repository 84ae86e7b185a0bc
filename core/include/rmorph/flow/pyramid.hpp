// Mask-aware image pyramids for the coarse-to-fine optical flow of the paper's sec. 2.2: Gaussian and
// Laplacian (band-pass) pyramids of a multi-channel image with a coverage mask, built by normalised
// convolution (Knutsson & Westin 1993) so that the boundary of a scan's data — an artificial boundary, in
// the paper's words — creates no step, no spurious value and no gradient.
//
// Level 0 is the input at full resolution; level k + 1 has ⌈w/2⌉ × ⌈h/2⌉ pixels and its pixel (x, y) sits
// at (2x, 2y) of level k. Values at pixels that are not covered never enter any level (they may be
// garbage, NaN included).
#pragma once

#include <cstdint>
#include <vector>

#include "rmorph/common/status.hpp"
#include "rmorph/param/image.hpp"

namespace rmorph::flow {

enum class PyramidKind {
  kGaussian,   ///< each level is the normalised 5-tap binomial low-pass of the one below, subsampled
  kLaplacian,  ///< each level is the Gaussian level minus its own normalised binomial blur (a band-pass)
};

/// One level. Planar, row-major, like param::Image: channel c, row y, column x at (c·height + y)·width + x.
struct PyramidLevel {
  int width = 0;
  int height = 0;
  int channels = 0;
  std::vector<float> data;      ///< channels·height·width features; 0 where coverage is 0
  std::vector<float> grad_x;    ///< ∂/∂x of `data` (per pixel of this level), 0 where not defined
  std::vector<float> grad_y;    ///< ∂/∂y, likewise
  std::vector<float> coverage;  ///< height·width covered fraction in [0, 1] (level 0: the mask)
  std::vector<std::uint8_t> mask;  ///< height·width flags: 1 where coverage ≥ 0.5 (level 0: the input mask)

  [[nodiscard]] std::size_t pixels() const {
    return static_cast<std::size_t>(width) * static_cast<std::size_t>(height);
  }
  [[nodiscard]] const float* plane(int c) const { return data.data() + static_cast<std::size_t>(c) * pixels(); }
};

struct Pyramid {
  std::vector<PyramidLevel> levels;  ///< levels[0] is full resolution
  std::vector<float> scratch;        ///< working memory of build_pyramid, kept so rebuilding allocates nothing
};

/// Number of levels for a w × h image when the coarsest side must stay ≥ min_side: the largest L ≥ 1
/// with min(w_{L−1}, h_{L−1}) ≥ min_side, w_{k+1} = ⌈w_k/2⌉ (1 when the image itself is smaller).
int auto_levels(int width, int height, int min_side);

/// Builds `levels` levels of `image` into `out`, reusing its buffers (no allocation when `out` already
/// held a pyramid of the same shape).
///  - Gaussian level k + 1 = N(m_k·G_k) / N(m_k) at even pixels, with N the separable binomial
///    [1 4 6 4 1]/16 restricted to the image, m_k the coverage of level k; coverage_{k+1} = N(m_k) / N(1).
///  - Laplacian level k = G_k − N_k(mask_k·G_k) / N_k(mask_k), the full-resolution normalised blur over
///    covered pixels only (the coarsest level too, so every level is band-pass).
///  - Gradients: central differences where both neighbours are covered, one-sided where one is, 0 where
///    neither is or the pixel itself is not covered: no difference ever spans a mask edge.
/// Errors (kInvalidArgument): levels < 1, an image that is empty or whose data / mask sizes do not match
/// width·height·channels, a null `out`.
Status build_pyramid(const param::Image& image, int levels, PyramidKind kind, Pyramid* out);

}  // namespace rmorph::flow
