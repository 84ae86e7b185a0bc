// Decoding of texture images (PNG, JPEG, BMP, TGA… through stb_image) into mesh::TextureImage, for the OBJ
// (.mtl map_Kd) and glTF (base colour texture) readers. Private to rmorph_io.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "rmorph/common/eigen.hpp"
#include "rmorph/common/status.hpp"
#include "rmorph/mesh/texture.hpp"

namespace rmorph::io::image_detail {

/// The most pixels a texture may have (refused before decoding): 8192² = 64 M pixels, 192 MB decoded.
inline constexpr std::int64_t kMaxTexturePixels = mesh::kMaxTextureTexels;

/// Decodes an encoded image to sRGB bytes (alpha dropped). Errors (kInvalidData): "<what>: not an image
/// stb_image can decode (…)", "<what>: W×H pixels exceed the limit of …".
StatusOr<mesh::TextureImage> decode_image(std::span<const std::uint8_t> bytes, const std::string& what);

}  // namespace rmorph::io::image_detail

namespace rmorph::io::image_detail {

/// PNG bytes of an image (8-bit RGB; a colour factor other than 1 is multiplied into the texels in
/// linear RGB first). Errors: kInvalidArgument for an image whose size does not match its texels.
StatusOr<std::vector<std::uint8_t>> encode_png(const mesh::TextureImage& image);

}  // namespace rmorph::io::image_detail
