// Texture images on a mesh and their filtered sampling (mesh/texture.hpp): sRGB decoding by
// IEC 61966-2-1, bilinear reads with repeat wrapping, and trilinear mip-mapping (Williams 1983).
#include "rmorph/mesh/texture.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <string>

namespace rmorph::mesh {

double srgb_to_linear(double v) {
  if (std::isnan(v)) return v;
  v = std::clamp(v, 0.0, 1.0);
  return v <= 0.04045 ? v / 12.92 : std::pow((v + 0.055) / 1.055, 2.4);
}

double linear_to_srgb(double v) {
  if (std::isnan(v)) return v;
  v = std::clamp(v, 0.0, 1.0);
  return v <= 0.0031308 ? 12.92 * v : 1.055 * std::pow(v, 1.0 / 2.4) - 0.055;
}

namespace {

const std::array<float, 256>& srgb8_table() {
  static const std::array<float, 256> table = [] {
    std::array<float, 256> t{};
    for (int i = 0; i < 256; ++i) t[static_cast<std::size_t>(i)] = static_cast<float>(srgb_to_linear(i / 255.0));
    return t;
  }();
  return table;
}

int wrap(long long i, int n) {
  const long long m = i % n;
  return static_cast<int>(m < 0 ? m + n : m);
}

/// Bilinear read of a w × h sRGB-byte image at (u, v) (texel centres at (i + 0.5) / w), linear RGB.
Vector3f bilinear_rgb8(int w, int h, const std::uint8_t* rgb, double u, double v) {
  const auto& lut = srgb8_table();
  if (!std::isfinite(u) || !std::isfinite(v)) {
    u = 0.5 / w;
    v = 0.5 / h;
  }
  // Only the fractional part matters (repeat): kept first, so that huge coordinates stay exact enough.
  const double x = (u - std::floor(u)) * w - 0.5, y = (v - std::floor(v)) * h - 0.5;
  const double x0 = std::floor(x), y0 = std::floor(y);
  const double ax = x - x0, ay = y - y0;
  Vector3f out = Vector3f::Zero();
  for (int dy = 0; dy < 2; ++dy) {
    for (int dx = 0; dx < 2; ++dx) {
      const int xi = wrap(static_cast<long long>(x0) + dx, w), yi = wrap(static_cast<long long>(y0) + dy, h);
      const auto wgt = static_cast<float>((dx ? ax : 1.0 - ax) * (dy ? ay : 1.0 - ay));
      const std::uint8_t* p = rgb + 3 * (static_cast<std::size_t>(yi) * static_cast<std::size_t>(w) + static_cast<std::size_t>(xi));
      for (int c = 0; c < 3; ++c) out[c] += wgt * lut[p[c]];
    }
  }
  return out;
}

/// The tables that turn linear values into the nearest sRGB byte, round(255 · linear_to_srgb(v)): the
/// linear value of every byte + 0.5 (`upper`, the last +inf), and for each of 4096 bins of v the answer
/// at the bin's lower edge (`start`), from which a step or two up `upper` finds it (a pow per texel made
/// the pyramid of a 4-Mtexel scan texture slow).
struct ToSrgb8 {
  std::array<double, 256> upper{};
  std::array<std::uint8_t, 4097> start{};
  ToSrgb8() {
    for (int b = 0; b < 255; ++b) upper[static_cast<std::size_t>(b)] = srgb_to_linear((b + 0.5) / 255.0);
    upper[255] = std::numeric_limits<double>::infinity();
    int b = 0;
    for (int i = 0; i <= 4096; ++i) {
      while (upper[static_cast<std::size_t>(b)] <= i / 4096.0) ++b;
      start[static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(b);
    }
  }
  [[nodiscard]] std::uint8_t operator()(double linear) const {
    if (!(linear > 0.0)) return 0;  // also NaN
    if (linear >= 1.0) return 255;
    std::size_t b = start[static_cast<std::size_t>(linear * 4096.0)];
    while (upper[b] <= linear) ++b;
    return static_cast<std::uint8_t>(b);
  }
};

}  // namespace

float srgb8_to_linear(std::uint8_t v) { return srgb8_table()[v]; }

Vector3f sample_bilinear(const TextureImage& image, float u, float v) {
  if (image.width <= 0 || image.height <= 0) return image.factor;
  return bilinear_rgb8(image.width, image.height, image.rgb.data(), u, v).cwiseProduct(image.factor);
}

Status validate(const SurfaceTexture& texture, Eigen::Index num_triangles) {
  if (texture.image.size() != num_triangles) {
    return invalid_data("the texture has image indices for " + std::to_string(texture.image.size()) +
                        " triangles but the mesh has " + std::to_string(num_triangles));
  }
  if (texture.uv.cols() != 3 * num_triangles) {
    return invalid_data("the texture has " + std::to_string(texture.uv.cols()) + " corner coordinates for " +
                        std::to_string(num_triangles) + " triangles (3 each)");
  }
  const auto ni = static_cast<int>(texture.images.size());
  for (Eigen::Index t = 0; t < num_triangles; ++t) {
    const int i = texture.image[t];
    if (i < -1 || i >= ni) {
      return invalid_data("triangle " + std::to_string(t) + " refers to texture image " + std::to_string(i) +
                          " but there are " + std::to_string(ni));
    }
  }
  for (int i = 0; i < ni; ++i) {
    const std::string what = "texture image " + std::to_string(i);
    if (!texture.images[static_cast<std::size_t>(i)]) return invalid_data(what + " is missing (null)");
    const TextureImage& im = *texture.images[static_cast<std::size_t>(i)];
    if (im.width <= 0 || im.height <= 0 || static_cast<std::int64_t>(im.width) * im.height > kMaxTextureTexels) {
      return invalid_data(what + " has " + std::to_string(im.width) + "×" + std::to_string(im.height) +
                          " texels (1 to " + std::to_string(kMaxTextureTexels) + " allowed)");
    }
    if (im.rgb.size() != 3 * static_cast<std::size_t>(im.width) * static_cast<std::size_t>(im.height)) {
      return invalid_data(what + " has " + std::to_string(im.rgb.size()) + " bytes for " + std::to_string(im.width) +
                          "×" + std::to_string(im.height) + " texels (3 each)");
    }
    if (!im.factor.allFinite()) return invalid_data(what + " has a non-finite colour factor");
  }
  return ok_status();
}

StatusOr<TextureSampler> TextureSampler::build(std::shared_ptr<const SurfaceTexture> texture) {
  if (!texture) return invalid_argument("texture sampler: no texture");
  RMORPH_RETURN_IF_ERROR(validate(*texture, texture->num_triangles()));
  TextureSampler s;
  s.texture_ = std::move(texture);
  static const ToSrgb8 to_srgb8;
  const std::array<float, 256>& lut = srgb8_table();
  s.levels_.resize(s.texture_->images.size());
  for (std::size_t i = 0; i < s.texture_->images.size(); ++i) {
    const TextureImage& im = *s.texture_->images[i];
    int w = im.width, h = im.height;
    const std::uint8_t* src = im.rgb.data();
    while (w > 1 || h > 1) {
      // Each texel of the next level is the mean of the (up to) 2 × 2 texels it covers; an odd last row
      // or column folds into the level's last texel (its 2 × 3 or 3 × 2 block), so no texel is dropped.
      Level next;
      next.width = std::max(1, w / 2);
      next.height = std::max(1, h / 2);
      next.rgb.resize(3 * static_cast<std::size_t>(next.width) * static_cast<std::size_t>(next.height));
      for (int y = 0; y < next.height; ++y) {
        const int ya = 2 * y, yb = (y == next.height - 1) ? h : std::min(h, 2 * y + 2);
        for (int x = 0; x < next.width; ++x) {
          const int xa = 2 * x, xb = (x == next.width - 1) ? w : std::min(w, 2 * x + 2);
          double sum[3] = {0, 0, 0};
          for (int yy = ya; yy < yb; ++yy) {
            for (int xx = xa; xx < xb; ++xx) {
              const std::uint8_t* p = src + 3 * (static_cast<std::size_t>(yy) * static_cast<std::size_t>(w) + static_cast<std::size_t>(xx));
              for (int c = 0; c < 3; ++c) sum[c] += lut[p[c]];
            }
          }
          const double count = static_cast<double>((yb - ya) * (xb - xa));
          std::uint8_t* q = next.rgb.data() + 3 * (static_cast<std::size_t>(y) * static_cast<std::size_t>(next.width) + static_cast<std::size_t>(x));
          for (int c = 0; c < 3; ++c) q[c] = to_srgb8(sum[c] / count);
        }
      }
      s.levels_[i].push_back(std::move(next));
      const Level& last = s.levels_[i].back();
      w = last.width;
      h = last.height;
      src = last.rgb.data();
    }
  }
  return s;
}

bool TextureSampler::textured(Eigen::Index t) const {
  return t >= 0 && t < texture_->image.size() && texture_->image[t] >= 0;
}

Eigen::Vector2d TextureSampler::uv(Eigen::Index t, const Vector3d& bary) const {
  Eigen::Vector2d out = Eigen::Vector2d::Zero();
  for (int k = 0; k < 3; ++k) out += bary[k] * texture_->uv.col(3 * t + k).cast<double>();
  return out;
}

Vector3f TextureSampler::sample(int image, const Eigen::Vector2d& uv, double footprint) const {
  const TextureImage& im = *texture_->images[static_cast<std::size_t>(image)];
  const std::vector<Level>& lv = levels_[static_cast<std::size_t>(image)];
  const auto read = [&](int level) {
    const Vector3f c = level == 0 ? bilinear_rgb8(im.width, im.height, im.rgb.data(), uv.x(), uv.y())
                                  : bilinear_rgb8(lv[static_cast<std::size_t>(level - 1)].width,
                                                  lv[static_cast<std::size_t>(level - 1)].height,
                                                  lv[static_cast<std::size_t>(level - 1)].rgb.data(), uv.x(), uv.y());
    return Vector3f(c.cwiseProduct(im.factor));
  };
  if (!(footprint > 1.0)) return read(0);  // also NaN
  const double lod = std::min(std::log2(footprint), static_cast<double>(lv.size()));
  const int l0 = static_cast<int>(std::floor(lod));
  const auto a = static_cast<float>(lod - l0);
  if (l0 >= static_cast<int>(lv.size()) || a == 0.0f) return read(l0);
  return (1.0f - a) * read(l0) + a * read(l0 + 1);
}

std::optional<Vector3f> TextureSampler::color(Eigen::Index t, const Vector3d& bary, double footprint) const {
  if (!textured(t)) return std::nullopt;
  return sample(texture_->image[t], uv(t, bary), footprint);
}

double TextureSampler::texels_per_unit(Eigen::Index t, double area) const {
  if (!textured(t) || !(area > 0.0)) return 0.0;
  const TextureImage& im = *texture_->images[static_cast<std::size_t>(texture_->image[t])];
  const Eigen::Vector2d a = texture_->uv.col(3 * t).cast<double>();
  const Eigen::Vector2d e1 = (texture_->uv.col(3 * t + 1).cast<double>() - a).cwiseProduct(Eigen::Vector2d(im.width, im.height));
  const Eigen::Vector2d e2 = (texture_->uv.col(3 * t + 2).cast<double>() - a).cwiseProduct(Eigen::Vector2d(im.width, im.height));
  const double texels2 = 0.5 * std::abs(e1.x() * e2.y() - e1.y() * e2.x());
  return std::isfinite(texels2) ? std::sqrt(texels2 / area) : 0.0;
}

}  // namespace rmorph::mesh
