// Texture decoding with stb_image and PNG encoding with stb_image_write (Sean Barrett, public domain;
// Debian's libstb-dev headers, compiled here with rmorph's options so that the native and wasm builds are
// the same). Sampling is mesh/texture's.
#include "image_decode.hpp"

#include <cmath>
#include <limits>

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
#define STB_IMAGE_WRITE_IMPLEMENTATION
#define STB_IMAGE_WRITE_STATIC
#define STBI_WRITE_NO_STDIO
#include <stb/stb_image_write.h>
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#elif defined(__clang__)
#pragma clang diagnostic pop
#endif

namespace rmorph::io::image_detail {

StatusOr<mesh::TextureImage> decode_image(std::span<const std::uint8_t> bytes, const std::string& what) {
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
  stbi_uc* data = stbi_load_from_memory(bytes.data(), len, &w, &h, &comp, 3);
  if (data == nullptr) {
    return invalid_data(what + ": the image cannot be decoded (" + std::string(stbi_failure_reason()) + ")");
  }
  mesh::TextureImage image;
  image.width = w;
  image.height = h;
  image.rgb.assign(data, data + 3 * static_cast<std::size_t>(w) * static_cast<std::size_t>(h));
  stbi_image_free(data);
  return image;
}

StatusOr<std::vector<std::uint8_t>> encode_png(const mesh::TextureImage& image) {
  if (image.width <= 0 || image.height <= 0 ||
      image.rgb.size() != 3 * static_cast<std::size_t>(image.width) * static_cast<std::size_t>(image.height)) {
    return invalid_argument("png: " + std::to_string(image.rgb.size()) + " bytes for " + std::to_string(image.width) +
                            "×" + std::to_string(image.height) + " texels");
  }
  const std::vector<std::uint8_t>* texels = &image.rgb;
  std::vector<std::uint8_t> tinted;
  if (image.factor != Vector3f::Ones()) {
    tinted.resize(image.rgb.size());
    for (std::size_t i = 0; i < image.rgb.size(); ++i) {
      const double v = mesh::srgb8_to_linear(image.rgb[i]) * image.factor[static_cast<int>(i % 3)];
      tinted[i] = static_cast<std::uint8_t>(std::lround(255.0 * mesh::linear_to_srgb(v)));
    }
    texels = &tinted;
  }
  std::vector<std::uint8_t> out;
  const int ok = stbi_write_png_to_func(
      [](void* ctx, void* data, int n) {
        auto* o = static_cast<std::vector<std::uint8_t>*>(ctx);
        o->insert(o->end(), static_cast<std::uint8_t*>(data), static_cast<std::uint8_t*>(data) + n);
      },
      &out, image.width, image.height, 3, texels->data(), 3 * image.width);
  if (ok == 0) return internal_error("png: stb_image_write failed");
  return out;
}

}  // namespace rmorph::io::image_detail
