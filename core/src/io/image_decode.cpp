// Texture decoding with stb_image (Sean Barrett, public domain; Debian's libstb-dev header, compiled here
// with rmorph's options so that the native and wasm builds are the same) and bilinear sampling in linear
// RGB (sRGB decoding by IEC 61966-2-1, rmorph::io::srgb_to_linear).
#include "image_decode.hpp"

#include <array>
#include <cmath>
#include <limits>

#include "rmorph/io/ply.hpp"  // srgb_to_linear

#define STB_IMAGE_IMPLEMENTATION
#define STB_IMAGE_STATIC
#define STBI_NO_STDIO
#define STBI_NO_HDR
#define STBI_NO_LINEAR
#define STBI_MAX_DIMENSIONS 65536
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wunused-parameter"
#pragma GCC diagnostic ignored "-Wunused-function"
#pragma GCC diagnostic ignored "-Wsign-compare"
#pragma GCC diagnostic ignored "-Wimplicit-fallthrough"
#pragma GCC diagnostic ignored "-Wmisleading-indentation"
#elif defined(__clang__)
#pragma clang diagnostic push
#pragma clang diagnostic ignored "-Wshadow"
#pragma clang diagnostic ignored "-Wunused-parameter"
#pragma clang diagnostic ignored "-Wunused-function"
#pragma clang diagnostic ignored "-Wsign-compare"
#pragma clang diagnostic ignored "-Wimplicit-fallthrough"
#endif
#include <stb/stb_image.h>
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#elif defined(__clang__)
#pragma clang diagnostic pop
#endif

namespace rmorph::io::image_detail {

namespace {

const std::array<float, 256>& srgb_table() {
  static const std::array<float, 256> table = [] {
    std::array<float, 256> t{};
    for (int i = 0; i < 256; ++i) t[static_cast<std::size_t>(i)] = srgb_to_linear(static_cast<float>(i) / 255.0f);
    return t;
  }();
  return table;
}

int wrap(long long i, int n) {
  const long long m = i % n;
  return static_cast<int>(m < 0 ? m + n : m);
}

}  // namespace

StatusOr<Rgba8Image> decode_image(std::span<const std::uint8_t> bytes, const std::string& what) {
  if (bytes.empty()) return invalid_data(what + ": empty image");
  if (bytes.size() > static_cast<std::size_t>(std::numeric_limits<int>::max())) {
    return invalid_data(what + ": the image is larger than 2 GiB");
  }
  const int len = static_cast<int>(bytes.size());
  int w = 0;
  int h = 0;
  int comp = 0;
  if (stbi_info_from_memory(bytes.data(), len, &w, &h, &comp) == 0) {
    return invalid_data(what + ": not an image stb_image can decode (" + std::string(stbi_failure_reason()) + ")");
  }
  if (w <= 0 || h <= 0 || static_cast<std::int64_t>(w) * h > kMaxTexturePixels) {
    return invalid_data(what + ": " + std::to_string(w) + "×" + std::to_string(h) + " pixels exceed the limit of " +
                        std::to_string(kMaxTexturePixels) + " pixels");
  }
  stbi_uc* data = stbi_load_from_memory(bytes.data(), len, &w, &h, &comp, 4);
  if (data == nullptr) {
    return invalid_data(what + ": the image cannot be decoded (" + std::string(stbi_failure_reason()) + ")");
  }
  Rgba8Image image;
  image.width = w;
  image.height = h;
  image.pixels.assign(data, data + 4 * static_cast<std::size_t>(w) * static_cast<std::size_t>(h));
  stbi_image_free(data);
  return image;
}

Vector3f sample_linear_rgb(const Rgba8Image& image, float u, float v, bool v_up) {
  const auto& lut = srgb_table();
  const int w = image.width;
  const int h = image.height;
  if (w <= 0 || h <= 0) return Vector3f::Ones();
  if (!std::isfinite(u) || !std::isfinite(v)) {
    u = 0.0f;
    v = v_up ? 1.0f : 0.0f;
  }
  // Texel centres at (i + 0.5) / w; keep the coordinate's fractional part so huge values stay exact enough.
  const double fu = static_cast<double>(u) - std::floor(static_cast<double>(u));
  double fv = static_cast<double>(v) - std::floor(static_cast<double>(v));
  if (v_up) fv = 1.0 - fv;
  const double x = fu * w - 0.5;
  const double y = fv * h - 0.5;
  const double x0 = std::floor(x);
  const double y0 = std::floor(y);
  const double ax = x - x0;
  const double ay = y - y0;
  Vector3f out = Vector3f::Zero();
  for (int dy = 0; dy < 2; ++dy) {
    for (int dx = 0; dx < 2; ++dx) {
      const int xi = wrap(static_cast<long long>(x0) + dx, w);
      const int yi = wrap(static_cast<long long>(y0) + dy, h);
      const double wgt = (dx ? ax : 1.0 - ax) * (dy ? ay : 1.0 - ay);
      const std::uint8_t* p = image.pixels.data() + 4 * (static_cast<std::size_t>(yi) * static_cast<std::size_t>(w) +
                                                         static_cast<std::size_t>(xi));
      for (int c = 0; c < 3; ++c) out[c] += static_cast<float>(wgt) * lut[p[c]];
    }
  }
  return out;
}

}  // namespace rmorph::io::image_detail
