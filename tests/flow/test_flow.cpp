// Tests of the masked multi-channel optical flow (core/src/flow/flow.cpp, the paper's sec. 2.2, eq. 3) on
// synthetic pairs with known flow. End-point error (EPE) = mean of ‖v − v_true‖ (pixels) over the "valid
// interior" of flow_pairs.hpp (≥ 8 px from the image edge, 7×7-covered in I₁ at p and in I₂ at the true
// target), whether or not the solver marked the pixel valid; the fraction it did mark is checked too.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstring>
#include <limits>

#include "flow/flow_pairs.hpp"
#include "rmorph/flow/flow.hpp"

namespace {

using namespace rmorph;
using flow::FlowField;
using flow::FlowOptions;
using flow::test::Displacement;
using flow::test::Texture;

Displacement translation(double tx, double ty) {
  return [=](double, double, double* dx, double* dy) {
    *dx = tx;
    *dy = ty;
  };
}

/// A smooth non-rigid warp of up to ~`amp` px plus a translation.
Displacement smooth_warp(double amp, double tx, double ty) {
  return [=](double x, double y, double* dx, double* dy) {
    *dx = tx + amp * std::sin(2 * std::numbers::pi * y / 140.0 + 0.3) * std::cos(2 * std::numbers::pi * x / 190.0);
    *dy = ty + amp * 0.8 * std::cos(2 * std::numbers::pi * x / 160.0 - 0.5) + 0.002 * amp * (x - 128.0);
  };
}

struct Case {
  param::Image i1, i2;
  FlowField truth;
};

Case make_case(int size, const std::vector<flow::test::Channel>& channels, const Displacement& d) {
  Case c;
  flow::test::make_pair(size, size, channels, d, &c.i1, &c.i2);
  c.truth = flow::test::true_flow(size, size, d);
  return c;
}

flow::test::Epe epe_of(const Case& c, const FlowField& f) {
  return flow::test::end_point_error(f, c.truth, flow::test::valid_interior(c.i1, c.i2, c.truth));
}

flow::test::Channel texture(std::uint64_t seed) {
  const Texture t(seed);
  return [t](double x, double y) { return t(x, y); };
}

bool same_bits(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

}  // namespace

TEST_CASE("flow: a linear ramp's translation is exact after one iteration (closed form)", "[flow]") {
  const double tx = 0.7, ty = -1.3;
  // Two ramps, one along x and one along y: the structure tensor is diagonal and the 1-iteration,
  // 1-level, unregularised solve is exactly t, because bilinear interpolation of a ramp is exact.
  const Case c = make_case(
      48, {[](double x, double) { return 0.05 * x; }, [](double, double y) { return 0.03 * y; }},
      translation(tx, ty));
  FlowOptions o;
  o.levels = 1;
  o.iterations = 1;
  o.regularization = 0.0;
  flow::FlowReport report;
  const auto f = flow::compute_flow(c.i1, c.i2, o, nullptr, &report);
  REQUIRE(f.ok());
  long valid = 0;
  double worst = 0.0;
  for (std::size_t i = 0; i < f->pixels(); ++i) {
    if (!f->valid[i]) continue;
    ++valid;
    worst = std::max(worst, std::hypot(f->u[i] - tx, f->v[i] - ty));
  }
  CHECK(worst < 1e-4);
  CHECK(valid > 0.9 * 46 * 46);  // only pixels whose target falls off the image lose validity
  REQUIRE(report.levels.size() == 1);
  CHECK(report.levels[0].energy_before > 1e-4);
  CHECK(report.levels[0].energy_after < 1e-6 * report.levels[0].energy_before);

  // One diagonal ramp: rank-one tensor g gᵀ. With regularisation ρ the update is g (g·t) / (|g|²(1 + ρ/2))
  // (λ = ρ·½·tr), the projection of t onto g shrunk by 1/(1 + ρ/2).
  const double gx = 0.04, gy = 0.03, rho = 0.1;
  const Case d = make_case(48, {[=](double x, double y) { return gx * x + gy * y; }}, translation(tx, ty));
  o.regularization = rho;
  const auto g = flow::compute_flow(d.i1, d.i2, o);
  REQUIRE(g.ok());
  const double proj = (gx * tx + gy * ty) / ((gx * gx + gy * gy) * (1 + rho / 2));
  worst = 0.0;
  valid = 0;
  for (std::size_t i = 0; i < g->pixels(); ++i) {
    if (!g->valid[i]) continue;
    ++valid;
    worst = std::max(worst, std::hypot(g->u[i] - gx * proj, g->v[i] - gy * proj));
    CHECK(g->confidence[i] < 1e-3);  // one-dimensional texture: the normal direction is unconstrained
  }
  CHECK(valid > 0.9 * 46 * 46);
  CHECK(worst < 1e-4);
}

TEST_CASE("flow: sub-pixel and multi-pixel translations of a smooth texture, EPE < 0.2 px", "[flow]") {
  const std::vector<std::pair<double, double>> shifts = {{0.3, -0.45}, {-0.8, 0.25}, {3.5, -2.25},
                                                         {-7.6, 5.3},  {8.0, 0.0},   {0.0, -8.0}};
  flow::FlowSolver solver;
  for (const auto& [tx, ty] : shifts) {
    const Case c = make_case(256, {texture(7)}, translation(tx, ty));
    FlowField f;
    flow::FlowReport report;
    REQUIRE(solver.compute(c.i1, c.i2, nullptr, &f, &report).ok());
    const auto e = epe_of(c, f);
    INFO("t = (" << tx << ", " << ty << "): EPE mean " << e.mean << " max " << e.max << " over " << e.count
                 << " px, valid " << e.valid_fraction);
    CHECK(e.count > 200 * 200);
    CHECK(e.mean < 0.2);
    CHECK(e.valid_fraction > 0.98);
    // The levels run coarsest first down to full resolution; the final energy is a small part of the zero
    // flow's (computed here independently), and no level raises it by more than interpolation noise (at
    // 16² a 0.3 px shift is 0.02 px: nothing to gain).
    REQUIRE(report.levels.size() == static_cast<std::size_t>(flow::auto_levels(256, 256, 16)));
    CHECK(report.levels.back().level == 0);
    CHECK(report.levels.back().width == 256);
    double zero_energy = 0.0;
    for (std::size_t i = 0; i < c.i1.data.size(); ++i) zero_energy += std::pow(c.i2.data[i] - c.i1.data[i], 2);
    zero_energy /= static_cast<double>(c.i1.data.size());
    CHECK(report.levels.back().energy_after < 0.1 * zero_energy);
    for (const auto& l : report.levels) {
      CHECK(l.energy_after < 1.25 * l.energy_before);
      CHECK(l.valid_fraction > 0.8);
      CHECK(l.valid_fraction <= 1.0);
    }
  }
}

TEST_CASE("flow: a smooth non-rigid warp, EPE < 0.2 px", "[flow]") {
  const Case c = make_case(256, {texture(11)}, smooth_warp(3.0, 1.5, -2.0));
  const auto f = flow::compute_flow(c.i1, c.i2);
  REQUIRE(f.ok());
  const auto e = epe_of(c, *f);
  INFO("EPE mean " << e.mean << " max " << e.max << " valid " << e.valid_fraction);
  CHECK(e.mean < 0.2);
  CHECK(e.valid_fraction > 0.98);
  // The zero flow is far worse: the test can tell a flow from none.
  const auto z = epe_of(c, FlowField::zeros(256, 256));
  CHECK(z.mean > 1.5);
}

TEST_CASE("flow: multi-channel, a flat channel adds nothing and breaks nothing", "[flow]") {
  const Displacement d = smooth_warp(2.0, -3.0, 1.0);
  const Case c = make_case(128, {texture(3), [](double, double) { return 0.7; }, texture(5)}, d);
  FlowOptions without_flat;
  without_flat.channel_weights = {1.0, 0.0, 1.0};
  FlowOptions heavy_flat;
  heavy_flat.channel_weights = {1.0, 100.0, 1.0};
  const auto a = flow::compute_flow(c.i1, c.i2);
  const auto b = flow::compute_flow(c.i1, c.i2, without_flat);
  const auto h = flow::compute_flow(c.i1, c.i2, heavy_flat);
  REQUIRE(a.ok());
  REQUIRE(b.ok());
  REQUIRE(h.ok());
  double diff = 0.0, diff_heavy = 0.0;
  for (std::size_t i = 0; i < a->pixels(); ++i) {
    diff = std::max(diff, static_cast<double>(std::hypot(a->u[i] - b->u[i], a->v[i] - b->v[i])));
    diff_heavy = std::max(diff_heavy, static_cast<double>(std::hypot(h->u[i] - b->u[i], h->v[i] - b->v[i])));
  }
  CHECK(diff < 1e-3);
  CHECK(diff_heavy < 1e-2);
  const auto e = epe_of(c, *a);
  INFO("EPE mean " << e.mean);
  CHECK(e.mean < 0.2);

  // The flat channel alone carries no information: the flow stays zero and finite, nothing is valid.
  FlowOptions only_flat;
  only_flat.channel_weights = {0.0, 1.0, 0.0};
  const auto z = flow::compute_flow(c.i1, c.i2, only_flat);
  REQUIRE(z.ok());
  long valid = 0;
  double biggest = 0.0;
  for (std::size_t i = 0; i < z->pixels(); ++i) {
    valid += z->valid[i];
    biggest = std::max({biggest, std::abs(static_cast<double>(z->u[i])), std::abs(static_cast<double>(z->v[i]))});
  }
  CHECK(valid == 0);
  CHECK(biggest == 0.0);
}

TEST_CASE("flow: masks with holes and an artificial boundary — garbage outside the masks changes nothing",
          "[flow]") {
  const int size = 256;
  const Displacement d = smooth_warp(2.0, 4.3, -2.7);
  Case c = make_case(size, {texture(21), texture(22)}, d);
  auto disc = [](int x, int y, int cx, int cy, int r) { return (x - cx) * (x - cx) + (y - cy) * (y - cy) <= r * r; };
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * size + x;
      c.i1.mask[i] = disc(x, y, 80, 90, 20) ? 0 : 1;
      // I₂: an artificial boundary (everything left of column 70 and below row 220 cut away) and a hole.
      c.i2.mask[i] = (x < 70 || y > 220 || disc(x, y, 170, 150, 25)) ? 0 : 1;
    }
  auto with_garbage = [&](float value, std::uint64_t seed) {
    Case g = c;
    flow::test::Rand r(seed);
    for (param::Image* im : {&g.i1, &g.i2})
      for (int ch = 0; ch < im->channels; ++ch)
        for (int y = 0; y < size; ++y)
          for (int x = 0; x < size; ++x)
            if (!im->covered(y, x))
              im->at(ch, y, x) = std::isnan(value) ? value : value * static_cast<float>(r.uniform() - 0.5);
    return g;
  };
  const Case zero = with_garbage(0.0f, 1), big = with_garbage(1e6f, 2),
             nan = with_garbage(std::numeric_limits<float>::quiet_NaN(), 3);
  flow::FlowSolver solver;
  FlowField fz, fb, fn;
  REQUIRE(solver.compute(zero.i1, zero.i2, nullptr, &fz).ok());
  REQUIRE(solver.compute(big.i1, big.i2, nullptr, &fb).ok());
  REQUIRE(solver.compute(nan.i1, nan.i2, nullptr, &fn).ok());
  CHECK(same_bits(fz.u, fb.u));
  CHECK(same_bits(fz.v, fb.v));
  CHECK(same_bits(fz.u, fn.u));
  CHECK(same_bits(fz.v, fn.v));
  CHECK(fz.valid == fn.valid);
  CHECK(same_bits(fz.confidence, fn.confidence));

  const auto e = epe_of(zero, fz);
  INFO("masked EPE mean " << e.mean << " max " << e.max << " over " << e.count << " px, valid " << e.valid_fraction);
  CHECK(e.count > 100 * 100);
  CHECK(e.mean < 0.2);
  CHECK(e.valid_fraction > 0.95);
  // Valid means: covered in I₁ at p, and I₂'s four taps at p + v(p) covered.
  long bad = 0;
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * size + x;
      if (!fz.valid[i]) continue;
      const double qx = x + fz.u[i], qy = y + fz.v[i];
      const int x0 = static_cast<int>(std::floor(qx)), y0 = static_cast<int>(std::floor(qy));
      const bool taps = x0 >= 0 && y0 >= 0 && x0 + 1 < size && y0 + 1 < size && zero.i2.covered(y0, x0) &&
                        zero.i2.covered(y0, x0 + 1) && zero.i2.covered(y0 + 1, x0) && zero.i2.covered(y0 + 1, x0 + 1);
      if (!zero.i1.covered(y, x) || !taps) ++bad;
    }
  CHECK(bad == 0);
  // Flow everywhere is finite, holes included (propagated from the neighbourhood).
  bool finite = true;
  for (std::size_t i = 0; i < fz.pixels(); ++i) finite = finite && std::isfinite(fz.u[i]) && std::isfinite(fz.v[i]);
  CHECK(finite);

  // The same pair with the masks ignored (the zeros outside taken as data) goes wrong near the artificial
  // boundary: the boundary is what the masks protect against.
  Case naive = zero;
  std::fill(naive.i1.mask.begin(), naive.i1.mask.end(), 1);
  std::fill(naive.i2.mask.begin(), naive.i2.mask.end(), 1);
  FlowField fnaive;
  REQUIRE(solver.compute(naive.i1, naive.i2, nullptr, &fnaive).ok());
  const auto en = flow::test::end_point_error(fnaive, zero.truth, flow::test::valid_interior(zero.i1, zero.i2, zero.truth));
  INFO("mask-blind EPE mean " << en.mean);
  CHECK(en.mean > 2.0 * e.mean);
}

TEST_CASE("flow: the Laplacian pyramid ignores a smooth brightness offset between the images", "[flow]") {
  const Texture t(31);
  const Displacement d = translation(2.6, -1.4);
  Case c = make_case(256, {[t](double x, double y) { return t(x, y); }}, d);
  for (int y = 0; y < 256; ++y)
    for (int x = 0; x < 256; ++x) c.i2.at(0, y, x) += static_cast<float>(0.4 + 0.3 * std::sin(x / 90.0 + y / 120.0));
  FlowOptions lap;
  lap.pyramid = flow::PyramidKind::kLaplacian;
  const auto fl = flow::compute_flow(c.i1, c.i2, lap);
  REQUIRE(fl.ok());
  const auto el = epe_of(c, *fl);
  INFO("Laplacian EPE mean " << el.mean);
  CHECK(el.mean < 0.2);
}

TEST_CASE("flow: an initial flow is refined and keeps its detail", "[flow]") {
  // 20 px is beyond what two levels can capture from zero; from the true flow plus an error of 1 px it is not.
  const Displacement d = smooth_warp(2.0, 20.0, -3.0);
  const Case c = make_case(128, {texture(41)}, d);
  FlowOptions two;
  two.levels = 2;
  const auto cold = flow::compute_flow(c.i1, c.i2, two);
  REQUIRE(cold.ok());
  FlowField init = c.truth;
  for (std::size_t i = 0; i < init.pixels(); ++i) {
    init.u[i] += 0.8f;
    init.v[i] -= 0.6f;
  }
  FlowField warm = init;
  flow::FlowSolver solver(two);
  REQUIRE(solver.compute(c.i1, c.i2, &warm, &warm).ok());  // initial may alias the output
  const auto ec = epe_of(c, *cold), ew = epe_of(c, warm);
  INFO("cold EPE " << ec.mean << ", warm EPE " << ew.mean);
  CHECK(ec.mean > 1.0);
  CHECK(ew.mean < 0.2);
}

TEST_CASE("flow: a reused solver gives the one-off result, across sizes", "[flow]") {
  const Case a = make_case(96, {texture(51)}, translation(1.2, 0.4));
  const Case b = make_case(64, {texture(52), texture(53)}, translation(-0.5, 2.0));
  const auto ref_a = flow::compute_flow(a.i1, a.i2);
  const auto ref_b = flow::compute_flow(b.i1, b.i2);
  REQUIRE(ref_a.ok());
  REQUIRE(ref_b.ok());
  flow::FlowSolver solver;
  FlowField f;
  for (int round = 0; round < 2; ++round) {
    REQUIRE(solver.compute(a.i1, a.i2, nullptr, &f).ok());
    CHECK(same_bits(f.u, ref_a->u));
    CHECK(same_bits(f.v, ref_a->v));
    REQUIRE(solver.compute(b.i1, b.i2, nullptr, &f).ok());
    CHECK(same_bits(f.u, ref_b->u));
    CHECK(same_bits(f.v, ref_b->v));
    CHECK(f.width == 64);
  }
}

TEST_CASE("flow: cancellation between levels leaves the output untouched", "[flow]") {
  const Case c = make_case(64, {texture(61)}, translation(1.0, 1.0));
  FlowField out = FlowField::zeros(3, 3);
  out.u[4] = 42.0f;
  CancelToken token;
  token.cancel();
  flow::FlowSolver solver;
  const Status s = solver.compute(c.i1, c.i2, nullptr, &out, nullptr, nullptr, &token);
  CHECK(s.code() == StatusCode::kCancelled);
  CHECK(out.width == 3);
  CHECK(out.u[4] == 42.0f);
  // Cancelled from the progress report of the first level: the next level sees it.
  CancelToken later;
  int reports = 0;
  CallbackProgress progress([&](std::string_view phase, double fraction, std::string_view) {
    CHECK(phase == "flow");
    CHECK(fraction > 0.0);
    CHECK(fraction <= 1.0);
    ++reports;
    later.cancel();
  });
  const Status t = solver.compute(c.i1, c.i2, nullptr, &out, nullptr, &progress, &later);
  CHECK(t.code() == StatusCode::kCancelled);
  CHECK(reports == 1);
  CHECK(out.u[4] == 42.0f);
}

TEST_CASE("flow: bad input is refused with a message", "[flow]") {
  const Case c = make_case(32, {texture(71), texture(72)}, translation(0.5, 0.5));
  FlowField out;
  flow::FlowSolver solver;
  auto run = [&](const param::Image& a, const param::Image& b, const FlowField* init = nullptr) {
    return solver.compute(a, b, init, &out);
  };
  CHECK(run(c.i1, c.i2).ok());
  const param::Image small = param::Image::zeros(16, 32, 2);
  CHECK(run(c.i1, small).code() == StatusCode::kInvalidArgument);
  const param::Image one = param::Image::zeros(32, 32, 1);
  CHECK(run(c.i1, one).code() == StatusCode::kInvalidArgument);
  const param::Image line = param::Image::zeros(1, 5, 2);
  CHECK(run(line, line).code() == StatusCode::kInvalidArgument);
  param::Image broken = c.i1;
  broken.data.pop_back();
  CHECK(run(broken, c.i2).code() == StatusCode::kInvalidArgument);

  param::Image nan = c.i2;
  nan.at(1, 5, 7) = std::numeric_limits<float>::quiet_NaN();
  const Status s = run(c.i1, nan);
  CHECK(s.code() == StatusCode::kInvalidData);
  CHECK_THAT(s.message(), Catch::Matchers::Contains("image 2 channel 1 pixel (7, 5)"));
  nan.mask[5 * 32 + 7] = 0;  // not covered: never read
  CHECK(run(c.i1, nan).ok());

  FlowField wrong = FlowField::zeros(31, 32);
  CHECK(run(c.i1, c.i2, &wrong).code() == StatusCode::kInvalidArgument);
  FlowField inf = FlowField::zeros(32, 32);
  inf.v[3] = std::numeric_limits<float>::infinity();
  CHECK(run(c.i1, c.i2, &inf).code() == StatusCode::kInvalidData);

  auto with = [&](auto edit) {
    FlowOptions o;
    edit(o);
    solver.set_options(o);
    const Status st = run(c.i1, c.i2);
    solver.set_options({});
    return st.code();
  };
  CHECK(with([](FlowOptions& o) { o.iterations = 0; }) == StatusCode::kInvalidArgument);
  CHECK(with([](FlowOptions& o) { o.levels = -1; }) == StatusCode::kInvalidArgument);
  CHECK(with([](FlowOptions& o) { o.min_level_size = 1; }) == StatusCode::kInvalidArgument);
  CHECK(with([](FlowOptions& o) { o.window_sigma = 0.0; }) == StatusCode::kInvalidArgument);
  CHECK(with([](FlowOptions& o) { o.regularization = -1.0; }) == StatusCode::kInvalidArgument);
  CHECK(with([](FlowOptions& o) { o.min_valid_weight = 1.5; }) == StatusCode::kInvalidArgument);
  CHECK(with([](FlowOptions& o) { o.channel_weights = {1.0}; }) == StatusCode::kInvalidArgument);
  CHECK(with([](FlowOptions& o) { o.channel_weights = {1.0, -1.0}; }) == StatusCode::kInvalidArgument);
  CHECK(with([](FlowOptions& o) { o.channel_weights = {0.0, 0.0}; }) == StatusCode::kInvalidArgument);
  CHECK(with([](FlowOptions& o) { o.levels = 50; }) == StatusCode::kOk);  // clamped
  CHECK(solver.compute(c.i1, c.i2, nullptr, nullptr).code() == StatusCode::kInvalidArgument);
}
