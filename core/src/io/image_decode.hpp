// Decoding of texture images (PNG, JPEG, BMP, TGA… through stb_image) and per-vertex sampling of them, for
// the OBJ (.mtl map_Kd) and glTF (base colour texture) readers. Private to rmorph_io.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "rmorph/common/eigen.hpp"
#include "rmorph/common/status.hpp"

namespace rmorph::io::image_detail {

/// An 8-bit RGBA image, rows top first.
struct Rgba8Image {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> pixels;  ///< 4·width·height bytes
};

/// The most pixels a texture may have (refused before decoding): 8192² = 64 M pixels, 256 MB decoded.
inline constexpr std::int64_t kMaxTexturePixels = 8192LL * 8192LL;

/// Decodes an encoded image. Errors (kInvalidData): "<what>: not an image stb_image can decode (…)",
/// "<what>: W×H pixels exceed the limit of …".
StatusOr<Rgba8Image> decode_image(std::span<const std::uint8_t> bytes, const std::string& what);

/// Bilinear sample at texture coordinates (u, v) with repeat wrapping; `v_up` true when v = 0 is the
/// image's bottom row (OBJ), false when it is the top row (glTF). Texels are sRGB-encoded and the result
/// is linear RGB (interpolated in linear space). Non-finite coordinates sample texel (0, 0).
Vector3f sample_linear_rgb(const Rgba8Image& image, float u, float v, bool v_up);

}  // namespace rmorph::io::image_detail
