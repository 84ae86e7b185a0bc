// Colour mapped onto a mesh through texture coordinates: the texture images of a scan (OBJ's map_Kd,
// glTF's baseColorTexture) and the per-corner (u, v) that place them on its triangles, so that the colour
// of any surface point (triangle, barycentric coordinates) can be read at the image's own resolution
// rather than at the vertices' (the paper's sec. 2.1 images (r, R, G, B) at the scanner's resolution).
//
// Sampling is trilinear over a mip pyramid (Williams, "Pyramidal parametrics", SIGGRAPH 1983): a query
// gives the footprint of what it stands for in texels of the full image, and the two pyramid levels
// around it are read bilinearly and blended, so that a cylindrical-image pixel or a vertex that covers
// many texels gets their mean, not one texel's noise. Averages are formed in linear RGB.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "rmorph/common/eigen.hpp"
#include "rmorph/common/status.hpp"

namespace rmorph::mesh {

/// sRGB transfer function and its inverse on [0, 1] (IEC 61966-2-1); NaN passes through, other values
/// are clamped to [0, 1] first.
double srgb_to_linear(double v);
double linear_to_srgb(double v);
/// srgb_to_linear(i / 255) for i = 0…255.
float srgb8_to_linear(std::uint8_t v);

/// An 8-bit sRGB image, rows top first (row 0 is v = 0), 3 bytes per texel.
struct TextureImage {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> rgb;       ///< 3·width·height bytes, sRGB-encoded
  Vector3f factor = Vector3f::Ones();  ///< linear RGB multiplier of every texel (glTF baseColorFactor; 1 for OBJ)
};

/// The most texels a texture image may have: 8192² = 64 M (192 MB decoded).
inline constexpr std::int64_t kMaxTextureTexels = 8192LL * 8192LL;

/// Bilinear sample (linear RGB, times image.factor) at texture coordinates (u, v), v = 0 the top row,
/// texel centres at ((i + 0.5) / width, (j + 0.5) / height), repeat wrapping. Non-finite coordinates read
/// texel (0, 0). An empty image gives factor.
Vector3f sample_bilinear(const TextureImage& image, float u, float v);

/// A mesh's texture: its images and, for every triangle, which image and the (u, v) of its corners.
struct SurfaceTexture {
  /// The images, shared (a part of a mesh keeps its whole images without copying them); none null.
  std::vector<std::shared_ptr<const TextureImage>> images;
  /// 2 × 3f: corner k of triangle t at column 3t + k, (u, v) with v = 0 the image's top row (glTF's
  /// convention; OBJ's v, 0 at the bottom, is flipped when read).
  Matrix2Xf uv;
  /// f entries: the image of triangle t, or −1 where it has none (it keeps the mesh's vertex colours).
  Eigen::VectorXi image;
  [[nodiscard]] Eigen::Index num_triangles() const { return image.size(); }
};

/// Checks a texture against a mesh of `num_triangles` triangles: sizes, image indices, image buffers.
/// kInvalidData naming what is wrong ("texture image 2 has 12 bytes for 4×4 texels").
Status validate(const SurfaceTexture& texture, Eigen::Index num_triangles);

/// A SurfaceTexture prepared for filtered reads: a mip pyramid per image (level 0 the image itself,
/// each further level the 2×2 mean in linear RGB of the one before, stored as sRGB bytes, down to 1×1;
/// a third more memory than the images). Keeps the texture alive; queries are const and thread-safe.
class TextureSampler {
 public:
  /// Builds the pyramids. Errors: those of `validate` (num_triangles = the texture's own count).
  static StatusOr<TextureSampler> build(std::shared_ptr<const SurfaceTexture> texture);

  [[nodiscard]] const SurfaceTexture& texture() const { return *texture_; }
  /// Whether triangle t has an image (false for t out of range).
  [[nodiscard]] bool textured(Eigen::Index t) const;
  /// Texture coordinates of the point with barycentric coordinates `bary` in triangle t (Σ bₖ uvₖ).
  /// Requires textured(t).
  [[nodiscard]] Eigen::Vector2d uv(Eigen::Index t, const Vector3d& bary) const;
  /// Linear RGB of image `image` at (u, v), averaged over a footprint of `footprint` texels of the full
  /// image (≤ 1: bilinear on the full image). Trilinear: the levels log₂(footprint) rounds between.
  [[nodiscard]] Vector3f sample(int image, const Eigen::Vector2d& uv, double footprint) const;
  /// The colour at barycentric coordinates `bary` of triangle t, over `footprint` texels, or nullopt
  /// when t has no image.
  [[nodiscard]] std::optional<Vector3f> color(Eigen::Index t, const Vector3d& bary, double footprint) const;
  /// Texels of triangle t's image per unit of a length whose square is `area` per triangle: the
  /// square root of (t's area in texels²) / `area`. With `area` the triangle's 3D area it is texels per
  /// mesh unit; with its area in cylindrical-image pixels, texels per pixel. 0 when t has no image or
  /// `area` is not positive.
  [[nodiscard]] double texels_per_unit(Eigen::Index t, double area) const;

 private:
  struct Level {
    int width = 0, height = 0;
    std::vector<std::uint8_t> rgb;
  };
  TextureSampler() = default;
  std::shared_ptr<const SurfaceTexture> texture_;
  std::vector<std::vector<Level>> levels_;  // per image, levels 1, 2, … (level 0 is the image)
};

}  // namespace rmorph::mesh
