// Tests of the mask-aware pyramids (core/src/flow/pyramid.cpp): a mask edge creates no value, no step
// and no gradient; uncovered pixels are never read; level sizes and counts.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstring>
#include <limits>

#include "flow/flow_pairs.hpp"
#include "rmorph/flow/pyramid.hpp"

namespace {

using namespace rmorph;
using flow::PyramidKind;

/// A w × h image with `channels` channels of f_c and a mask with a square hole and a cut-off corner.
param::Image holed(int w, int h, int channels, const std::function<double(int, int, int)>& f) {
  param::Image im = param::Image::zeros(w, h, channels);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const bool hole = x >= w / 3 && x < w / 3 + 9 && y >= h / 2 && y < h / 2 + 7;
      const bool cut = x + y < w / 4;
      im.mask[static_cast<std::size_t>(y) * w + x] = hole || cut ? 0 : 1;
      for (int c = 0; c < channels; ++c) im.at(c, y, x) = static_cast<float>(f(c, x, y));
    }
  return im;
}

}  // namespace

TEST_CASE("pyramid: level counts and sizes", "[flow]") {
  auto by_hand = [](int w, int h, int min_side) {
    int levels = 1;
    while (std::min((w + 1) / 2, (h + 1) / 2) >= min_side && (w > 1 || h > 1)) {
      w = (w + 1) / 2;
      h = (h + 1) / 2;
      ++levels;
    }
    return levels;
  };
  CHECK(flow::auto_levels(256, 256, 16) == 5);
  CHECK(flow::auto_levels(512, 512, 16) == 6);
  CHECK(flow::auto_levels(300, 200, 16) == by_hand(300, 200, 16));
  CHECK(flow::auto_levels(300, 200, 16) == 4);
  CHECK(flow::auto_levels(10, 10, 16) == 1);
  CHECK(flow::auto_levels(5, 3, 1) == by_hand(5, 3, 1));

  const param::Image im = holed(37, 20, 2, [](int c, int x, int y) { return c + 0.1 * x - 0.2 * y; });
  flow::Pyramid p;
  REQUIRE(flow::build_pyramid(im, 4, PyramidKind::kGaussian, &p).ok());
  REQUIRE(p.levels.size() == 4);
  CHECK(p.levels[1].width == 19);
  CHECK(p.levels[1].height == 10);
  CHECK(p.levels[3].width == 5);
  CHECK(p.levels[3].height == 3);
  CHECK(flow::build_pyramid(im, 0, PyramidKind::kGaussian, &p).code() == StatusCode::kInvalidArgument);
  param::Image bad = im;
  bad.mask.pop_back();
  CHECK(flow::build_pyramid(bad, 2, PyramidKind::kGaussian, &p).code() == StatusCode::kInvalidArgument);
  CHECK(flow::build_pyramid(im, 2, PyramidKind::kGaussian, nullptr).code() == StatusCode::kInvalidArgument);
}

TEST_CASE("pyramid: a constant image with holes stays constant with zero gradient at every level", "[flow]") {
  // The artificial boundary of the paper's sec. 2.2: with zeros (or anything) outside the mask a plain
  // pyramid would put a step at the mask edge; the normalised one keeps the constant.
  for (const PyramidKind kind : {PyramidKind::kGaussian, PyramidKind::kLaplacian}) {
    param::Image im = holed(64, 48, 2, [](int c, int, int) { return c == 0 ? 3.5 : -1.25; });
    for (std::size_t i = 0; i < im.pixels(); ++i)
      if (!im.mask[i]) im.data[i] = 1e6f;  // garbage outside the mask, channel 0
    flow::Pyramid p;
    REQUIRE(flow::build_pyramid(im, 4, kind, &p).ok());
    for (const flow::PyramidLevel& l : p.levels) {
      double worst_value = 0.0, worst_grad = 0.0;
      long covered = 0;
      for (int c = 0; c < 2; ++c) {
        const double expect = kind == PyramidKind::kLaplacian ? 0.0 : (c == 0 ? 3.5 : -1.25);
        for (std::size_t i = 0; i < l.pixels(); ++i) {
          const std::size_t o = static_cast<std::size_t>(c) * l.pixels() + i;
          worst_grad = std::max({worst_grad, std::abs(static_cast<double>(l.grad_x[o])),
                                 std::abs(static_cast<double>(l.grad_y[o]))});
          if (!l.mask[i]) continue;
          covered += c == 0;
          worst_value = std::max(worst_value, std::abs(l.data[o] - expect));
        }
      }
      INFO("level " << l.width << "×" << l.height);
      CHECK(covered > 0);
      CHECK(worst_value < 1e-5);
      CHECK(worst_grad < 1e-5);
    }
  }
}

TEST_CASE("pyramid: gradients never span a mask edge — coverage — garbage is never read", "[flow]") {
  // A ramp 0.3x − 0.1y: at level 0 every covered pixel with a covered neighbour gets the exact slope,
  // one-sided at mask edges.
  param::Image im = holed(40, 30, 1, [](int, int x, int y) { return 0.3 * x - 0.1 * y; });
  flow::Pyramid p;
  REQUIRE(flow::build_pyramid(im, 3, PyramidKind::kGaussian, &p).ok());
  const flow::PyramidLevel& l0 = p.levels[0];
  double worst = 0.0;
  for (int y = 0; y < 30; ++y)
    for (int x = 0; x < 40; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * 40 + x;
      if (!l0.mask[i]) {
        CHECK(l0.grad_x[i] == 0.0f);
        continue;
      }
      const bool hx = (x > 0 && l0.mask[i - 1]) || (x + 1 < 40 && l0.mask[i + 1]);
      const bool hy = (y > 0 && l0.mask[i - 40]) || (y + 1 < 30 && l0.mask[i + 40]);
      if (hx) worst = std::max(worst, std::abs(l0.grad_x[i] - 0.3));
      if (hy) worst = std::max(worst, std::abs(l0.grad_y[i] + 0.1));
    }
  CHECK(worst < 1e-5);

  // A full mask has coverage 1 everywhere at every level, borders included.
  param::Image full = im;
  std::fill(full.mask.begin(), full.mask.end(), 1);
  REQUIRE(flow::build_pyramid(full, 4, PyramidKind::kGaussian, &p).ok());
  for (const auto& l : p.levels)
    for (float c : l.coverage) CHECK(c == Approx(1.0f).margin(1e-6));

  // Garbage (NaN, huge) outside the mask gives bit-identical pyramids of both kinds.
  for (const PyramidKind kind : {PyramidKind::kGaussian, PyramidKind::kLaplacian}) {
    param::Image a = im, b = im;
    for (std::size_t i = 0; i < im.pixels(); ++i)
      if (!im.mask[i]) {
        a.data[i] = std::numeric_limits<float>::quiet_NaN();
        b.data[i] = -3e7f;
      }
    flow::Pyramid pa, pb;
    REQUIRE(flow::build_pyramid(a, 3, kind, &pa).ok());
    REQUIRE(flow::build_pyramid(b, 3, kind, &pb).ok());
    for (std::size_t k = 0; k < 3; ++k) {
      const auto& la = pa.levels[k];
      const auto& lb = pb.levels[k];
      CHECK(std::memcmp(la.data.data(), lb.data.data(), la.data.size() * sizeof(float)) == 0);
      CHECK(std::memcmp(la.grad_x.data(), lb.grad_x.data(), la.grad_x.size() * sizeof(float)) == 0);
      CHECK(std::memcmp(la.grad_y.data(), lb.grad_y.data(), la.grad_y.size() * sizeof(float)) == 0);
      CHECK(la.mask == lb.mask);
      bool finite = true;
      for (float v : la.data) finite = finite && std::isfinite(v);
      CHECK(finite);
    }
  }
}
