// Tests of textures on meshes (core/src/mesh/texture.cpp) and of the colour they give the cylindrical
// images (core/src/param/cylinder.cpp), the matcher (core/src/mesh/scan_matcher.cpp) and a part of a mesh
// (submesh.cpp): sRGB by its closed form, bilinear reads at texel centres and between them, the mip
// pyramid against means computed here, the texel density of a triangle, and a textured patch drawn into a
// cylindrical image whose stripes fall between the vertices (vertex colours cannot hold them) and whose
// fine checkerboard averages to its mean instead of aliasing. Issue 18 item 1.
#include <catch2/catch.hpp>

#include <cmath>
#include <functional>
#include <memory>
#include <numbers>

#include "rmorph/mesh/scan_matcher.hpp"
#include "rmorph/mesh/submesh.hpp"
#include "rmorph/mesh/texture.hpp"
#include "rmorph/param/cylinder.hpp"

using namespace rmorph;
using mesh::SurfaceTexture;
using mesh::TextureImage;
using mesh::TextureSampler;

namespace {

/// A w × h image of one sRGB byte value per texel from f(x, y) (grey).
TextureImage grey_image(int w, int h, const std::function<std::uint8_t(int, int)>& f) {
  TextureImage im;
  im.width = w;
  im.height = h;
  im.rgb.resize(3 * static_cast<std::size_t>(w) * static_cast<std::size_t>(h));
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int c = 0; c < 3; ++c) im.rgb[3 * (static_cast<std::size_t>(y) * w + x) + c] = f(x, y);
    }
  }
  return im;
}

/// A texture of one image on `triangles` triangles, all textured, corner coordinates zero.
std::shared_ptr<SurfaceTexture> one_image(TextureImage im, Eigen::Index triangles) {
  auto t = std::make_shared<SurfaceTexture>();
  t->images.push_back(std::make_shared<const TextureImage>(std::move(im)));
  t->uv = Matrix2Xf::Zero(2, 3 * triangles);
  t->image = Eigen::VectorXi::Zero(triangles);
  return t;
}

/// A patch of the cylinder of radius 1 about the y axis: columns × rows vertices over φ ∈ [−0.5, 0.5],
/// h ∈ [−0.5, 0.5], CCW seen from outside, textured with (u, v) = (φ + 0.5, 0.5 − h) on `image`.
mesh::Mesh textured_patch(int columns, int rows, TextureImage image) {
  mesh::Mesh m;
  m.positions.resize(3, columns * rows);
  m.colors = Matrix3Xf::Constant(3, columns * rows, 0.25f);  // vertex colours the texture overrides
  for (int j = 0; j < rows; ++j) {
    for (int i = 0; i < columns; ++i) {
      const double phi = -0.5 + static_cast<double>(i) / (columns - 1), h = -0.5 + static_cast<double>(j) / (rows - 1);
      m.positions.col(j * columns + i) = Vector3f(static_cast<float>(std::sin(phi)), static_cast<float>(h),
                                                  static_cast<float>(std::cos(phi)));
    }
  }
  std::vector<Eigen::Vector3i> t;
  for (int j = 0; j + 1 < rows; ++j) {
    for (int i = 0; i + 1 < columns; ++i) {
      const int a = j * columns + i, b = a + 1, c = a + columns, d = c + 1;
      t.emplace_back(a, b, c);
      t.emplace_back(b, d, c);
    }
  }
  m.triangles.resize(3, static_cast<Eigen::Index>(t.size()));
  for (std::size_t k = 0; k < t.size(); ++k) m.triangles.col(static_cast<Eigen::Index>(k)) = t[k];
  auto tex = one_image(std::move(image), m.num_triangles());
  const Eigen::Matrix3Xd cc = [&] {
    Eigen::Matrix3Xd c(3, m.num_vertices());
    for (Eigen::Index v = 0; v < m.num_vertices(); ++v) {
      c.col(v) = Vector3d(std::atan2(m.positions(0, v), m.positions(2, v)), m.positions(1, v), 1.0);
    }
    return c;
  }();
  for (Eigen::Index f = 0; f < m.num_triangles(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const Eigen::Index v = m.triangles(k, f);
      tex->uv.col(3 * f + k) = Eigen::Vector2f(static_cast<float>(cc(0, v) + 0.5), static_cast<float>(0.5 - cc(1, v)));
    }
  }
  m.texture = std::move(tex);
  return m;
}

param::CylinderFrame patch_frame(int size) {
  param::CylinderFrame f;
  f.phi_min = -0.5;
  f.phi_max = 0.5;
  f.h_min = -0.5;
  f.h_max = 0.5;
  f.width = size;
  f.height = size;
  return f;
}

}  // namespace

TEST_CASE("sRGB transfer functions: the closed form of IEC 61966-2-1 and its inverse", "[mesh][texture]") {
  CHECK(mesh::srgb_to_linear(0.5) == Approx(std::pow(0.555 / 1.055, 2.4)).epsilon(1e-12));
  CHECK(mesh::srgb_to_linear(0.02) == Approx(0.02 / 12.92).epsilon(1e-12));
  CHECK(mesh::srgb_to_linear(2.0) == 1.0);  // clamped
  for (int i = 0; i <= 255; ++i) {
    const double v = i / 255.0;
    CHECK(mesh::linear_to_srgb(mesh::srgb_to_linear(v)) == Approx(v).margin(1e-12));
    CHECK(mesh::srgb8_to_linear(static_cast<std::uint8_t>(i)) == Approx(mesh::srgb_to_linear(v)).epsilon(1e-6));
  }
  CHECK(std::isnan(mesh::srgb_to_linear(std::nan(""))));
}

TEST_CASE("texture: bilinear reads at texel centres, between them, with repeat and a colour factor",
          "[mesh][texture]") {
  // 2 × 2: top row red, green; bottom row blue, white (v = 0 is the top row).
  TextureImage im;
  im.width = 2;
  im.height = 2;
  im.rgb = {255, 0, 0, 0, 255, 0, 0, 0, 255, 255, 255, 255};
  const auto close = [](const Vector3f& a, const Vector3f& b) { return (a - b).cwiseAbs().maxCoeff() < 1e-6f; };
  CHECK(close(mesh::sample_bilinear(im, 0.25f, 0.25f), Vector3f(1, 0, 0)));
  CHECK(close(mesh::sample_bilinear(im, 0.75f, 0.25f), Vector3f(0, 1, 0)));
  CHECK(close(mesh::sample_bilinear(im, 0.25f, 0.75f), Vector3f(0, 0, 1)));
  CHECK(close(mesh::sample_bilinear(im, 1.75f, -0.25f), Vector3f(1, 1, 1)));  // repeat
  // The centre: the mean of the four in linear RGB.
  CHECK(close(mesh::sample_bilinear(im, 0.5f, 0.5f), Vector3f(0.5f, 0.5f, 0.5f)));
  // Halfway between red and green along u.
  CHECK(close(mesh::sample_bilinear(im, 0.5f, 0.25f), Vector3f(0.5f, 0.5f, 0)));
  im.factor = Vector3f(0.5f, 1, 2);
  CHECK(close(mesh::sample_bilinear(im, 0.25f, 0.25f), Vector3f(0.5f, 0, 0)));
  CHECK(close(mesh::sample_bilinear(im, std::nanf(""), 0.3f), Vector3f(0.5f, 0, 0)));  // texel (0, 0)
}

TEST_CASE("texture: the mip pyramid averages what a footprint covers", "[mesh][texture]") {
  // A 64 × 64 checkerboard of single black and white texels: its mean is 0.5 (linear).
  const auto board = grey_image(64, 64, [](int x, int y) { return (x + y) % 2 ? std::uint8_t{255} : std::uint8_t{0}; });
  auto sampler = TextureSampler::build(one_image(board, 1));
  REQUIRE(sampler.ok());
  // The quantisation of a level's texels to sRGB bytes: at most half a step, 0.5/255 in sRGB, times the
  // slope of the linear value over the sRGB one (about 1.5 near 0.5, 1.6 near 0.56): 0.0031 at most here.
  constexpr float kQuant = 0.0035f;
  const Eigen::Vector2d white(1.5 / 64, 0.5 / 64);  // texel (1, 0)
  CHECK(sampler->sample(0, white, 1.0).x() == Approx(1.0f).margin(1e-6));   // the texel itself
  CHECK(sampler->sample(0, white, 0.3).x() == Approx(1.0f).margin(1e-6));   // finer than a texel: level 0
  CHECK(sampler->sample(0, white, 2.0).x() == Approx(0.5f).margin(kQuant));  // level 1: 2 × 2 means
  CHECK(sampler->sample(0, white, 64.0).x() == Approx(0.5f).margin(kQuant));
  CHECK(sampler->sample(0, white, 1e9).x() == Approx(0.5f).margin(kQuant));  // beyond the last level
  // Trilinear: a footprint of √2 texels is halfway between level 0 (white, 1) and level 1 (0.5).
  CHECK(sampler->sample(0, white, std::sqrt(2.0)).x() == Approx(0.75f).margin(kQuant));

  // Odd sizes fold their last row and column into the last texel: a 3 × 3 image's level 1 is 1 × 1, the
  // mean of all nine texels.
  const auto odd = grey_image(3, 3, [](int x, int y) { return static_cast<std::uint8_t>(x == 2 || y == 2 ? 255 : 0); });
  auto s3 = TextureSampler::build(one_image(odd, 1));
  REQUIRE(s3.ok());
  CHECK(s3->sample(0, Eigen::Vector2d(0.5, 0.5), 3.0).x() == Approx(5.0f / 9.0f).margin(kQuant));
}

TEST_CASE("texture: a triangle's texel density, validation and a part of a mesh", "[mesh][texture]") {
  auto tex = one_image(grey_image(64, 64, [](int, int) { return std::uint8_t{128}; }), 2);
  tex->uv.col(0) = Eigen::Vector2f(0, 0);
  tex->uv.col(1) = Eigen::Vector2f(0.5f, 0);
  tex->uv.col(2) = Eigen::Vector2f(0, 0.5f);
  tex->image[1] = -1;
  auto sampler = TextureSampler::build(tex);
  REQUIRE(sampler.ok());
  // 0.5 · 32 · 32 = 512 texels² over an area of 2: 16 texels per unit.
  CHECK(sampler->texels_per_unit(0, 2.0) == Approx(16.0).epsilon(1e-12));
  CHECK(sampler->texels_per_unit(1, 2.0) == 0.0);  // untextured
  CHECK(sampler->texels_per_unit(0, 0.0) == 0.0);
  CHECK(sampler->uv(0, Vector3d(0.5, 0.25, 0.25)).isApprox(Eigen::Vector2d(0.125, 0.125)));
  CHECK_FALSE(sampler->color(1, Vector3d(1, 0, 0), 1.0).has_value());

  // Sizes that do not match the triangles, an image index out of range, a short image buffer.
  mesh::Mesh m;
  m.positions = Matrix3Xf::Random(3, 4);
  m.triangles.resize(3, 2);
  m.triangles << 0, 1, 1, 2, 2, 3;
  m.texture = tex;
  CHECK(mesh::validate(m).ok());
  auto bad = std::make_shared<SurfaceTexture>(*tex);
  bad->image.resize(1);
  m.texture = bad;
  CHECK(mesh::validate(m).message() == "the texture has image indices for 1 triangles but the mesh has 2");
  bad = std::make_shared<SurfaceTexture>(*tex);
  bad->image[1] = 3;
  m.texture = bad;
  CHECK(mesh::validate(m).message() == "triangle 1 refers to texture image 3 but there are 1");
  bad = std::make_shared<SurfaceTexture>(*tex);
  auto shortened = std::make_shared<TextureImage>(*tex->images[0]);
  shortened->rgb.resize(10);
  bad->images[0] = shortened;
  m.texture = bad;
  CHECK(mesh::validate(m).message() == "texture image 0 has 10 bytes for 64×64 texels (3 each)");
  CHECK(TextureSampler::build(bad).status().code() == StatusCode::kInvalidData);

  // keep_vertices keeps the kept triangles' corner coordinates and images, sharing the images.
  m.texture = tex;
  auto part = mesh::keep_vertices(m, {0, 1, 1, 1});
  REQUIRE(part.ok());
  REQUIRE(part->num_triangles() == 1);
  REQUIRE(part->has_texture());
  CHECK(part->texture->image[0] == -1);
  CHECK(part->texture->images[0] == tex->images[0]);
  CHECK(part->texture->uv.cols() == 3);
  CHECK(mesh::validate(*part).ok());
}

TEST_CASE("cylindrical image of a textured patch: the texture's detail between the vertices, filtered",
          "[mesh][texture][param]") {
  SECTION("stripes four times finer than the vertices") {
    // 64 × 64 texels, vertical stripes 8 texels wide; the patch has 3 × 3 vertices (a vertex every 32
    // texels), the image 64 × 64 pixels (one texel per pixel). Vertex colours would be one grey.
    const auto stripes = grey_image(64, 64, [](int x, int) { return (x / 8) % 2 ? std::uint8_t{255} : std::uint8_t{0}; });
    const mesh::Mesh m = textured_patch(3, 3, stripes);
    auto cyl = param::rasterize(m, patch_frame(64));
    REQUIRE(cyl.ok());
    // Pixel column x has φ at its centre, u = φ + 0.5 = (x + 0.5) / 64: texel column x. The chords of the
    // patch bend the surface inside the cylinder but (φ, h) is linear over each drawn triangle, so u is
    // exact up to rounding; pixels next to a stripe edge are skipped (bilinear blends the two there).
    int checked = 0, wrong = 0;
    for (int y = 2; y < 62; ++y) {
      for (int x = 0; x < 64; ++x) {
        if (x % 8 == 0 || x % 8 == 7 || !cyl->image.covered(y, x)) continue;
        const float expect = (x / 8) % 2 ? 1.0f : 0.0f;
        ++checked;
        wrong += std::abs(cyl->image.at(param::CylImage::kRed, y, x) - expect) > 0.01f;
        wrong += std::abs(cyl->image.at(param::CylImage::kBlue, y, x) - expect) > 0.01f;
      }
    }
    CHECK(checked > 2500);
    CHECK(wrong == 0);
    // Without the texture, the vertex colours (0.25) everywhere.
    mesh::Mesh plain = m;
    plain.texture = nullptr;
    auto flat = param::rasterize(plain, patch_frame(64));
    REQUIRE(flat.ok());
    CHECK(flat->image.at(param::CylImage::kRed, 32, 12) == Approx(0.25f));

    // ψ⁻¹'s colour is the texture's too (Parameterization::color), and so is the matcher's.
    auto param = param::Parameterization::build(m, patch_frame(64));
    REQUIRE(param.ok());
    const auto sp = param->inverse(Eigen::Vector2d(12.0, 30.0));  // texel column 12: white
    REQUIRE(sp.has_value());
    CHECK(param->color(*sp).value().x() == Approx(1.0f).margin(0.01));
    auto matcher = mesh::ScanMatcher::build(m);
    REQUIRE(matcher.ok());
    // φ = −0.5 + 12.5 / 64 (texel column 12), h = 0, just outside the surface.
    const double phi = -0.5 + 12.5 / 64.0;
    const Vector3d q(1.001 * std::sin(phi), 0.0, 1.001 * std::cos(phi));
    const mesh::ScanMatch hit = matcher->match(q, Vector3d(std::sin(phi), 0, std::cos(phi)), 0.1, 0.5);
    REQUIRE(hit.ok);
    // The matcher averages over one mean scan edge (~0.45 units, 29 texels): between the 8-texel stripes'
    // mean (0.5) and white; what matters is that it is the texture's, not the vertex colour 0.25.
    CHECK(hit.color.x() > 0.4);
    CHECK(hit.color.x() < 0.9);
  }
  SECTION("a checkerboard finer than the pixels averages to its mean") {
    // 1024 × 1024 single-texel checkerboard drawn at 64 × 64: 16 × 16 texels per pixel. Point samples
    // would give 0 or 1 (aliasing); the filtered read gives the mean, 0.5.
    const auto board = grey_image(1024, 1024, [](int x, int y) { return (x + y) % 2 ? std::uint8_t{255} : std::uint8_t{0}; });
    auto cyl = param::rasterize(textured_patch(5, 5, board), patch_frame(64));
    REQUIRE(cyl.ok());
    float lo = 1, hi = 0;
    for (int y = 2; y < 62; ++y) {
      for (int x = 2; x < 62; ++x) {
        if (!cyl->image.covered(y, x)) continue;
        lo = std::min(lo, cyl->image.at(param::CylImage::kGreen, y, x));
        hi = std::max(hi, cyl->image.at(param::CylImage::kGreen, y, x));
      }
    }
    CHECK(lo > 0.49f);
    CHECK(hi < 0.51f);
  }
}

TEST_CASE("texture: the pyramid's sRGB bytes are the nearest ones, as round(255 · linear_to_srgb(v))",
          "[mesh][texture]") {
  // A 2 × 1 image of bytes (a, b) has a 1 × 1 level 1 whose byte is that of the mean of their linear
  // values; checked against the closed form for every pair on a grid of byte values.
  for (int a = 0; a < 256; a += 5) {
    for (int b = 0; b < 256; b += 7) {
      TextureImage im;
      im.width = 2;
      im.height = 1;
      im.rgb = {static_cast<std::uint8_t>(a), static_cast<std::uint8_t>(a), static_cast<std::uint8_t>(a),
                static_cast<std::uint8_t>(b), static_cast<std::uint8_t>(b), static_cast<std::uint8_t>(b)};
      auto s = TextureSampler::build(one_image(im, 1));
      REQUIRE(s.ok());
      const double mean = 0.5 * (mesh::srgb_to_linear(a / 255.0) + mesh::srgb_to_linear(b / 255.0));
      const auto want = static_cast<int>(std::lround(255.0 * mesh::linear_to_srgb(mean)));
      const double got = s->sample(0, Eigen::Vector2d(0.5, 0.5), 2.0).x();
      // An exact tie (the mean on a threshold, as for a = 0, b = 7 in the linear segment) may go either
      // way: the pyramid sums float32 texel values.
      const double tie = 255.0 * mesh::linear_to_srgb(mean) - std::floor(255.0 * mesh::linear_to_srgb(mean));
      if (std::abs(tie - 0.5) < 1e-6) continue;
      CHECK(got == Approx(mesh::srgb_to_linear(want / 255.0)).margin(1e-6));
    }
  }
}
