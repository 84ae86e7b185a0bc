// A multi-channel float image with a coverage mask: the cylindrical image I(φ, h) = (r, R, G, B) of the
// paper's sec. 2.1 (DESIGN.md §1), and the input of the optical flow of sec. 2.2 (core/flow).
//
// Layout: planar, row-major. Channel c, row y, column x is data[(c·height + y)·width + x]. Pixel centres
// sit at integer coordinates (x, y), x ∈ [0, width), y ∈ [0, height). For a cylindrical image the column
// grows with φ and the row grows downwards, i.e. with decreasing h, so that the image looks upright.
// mask[y·width + x] is 1 where the pixel is covered by the surface (its values are meaningful) and 0
// elsewhere (values there are 0 and must not be used).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace rmorph::param {

struct Image {
  int width = 0;
  int height = 0;
  int channels = 0;
  std::vector<float> data;          ///< channels·height·width values, planar (see the file comment)
  std::vector<std::uint8_t> mask;   ///< height·width flags, 1 = covered

  /// A width × height image of `channels` zero channels and an all-zero mask.
  static Image zeros(int width, int height, int channels) {
    Image im;
    im.width = width;
    im.height = height;
    im.channels = channels;
    im.data.assign(static_cast<std::size_t>(channels) * static_cast<std::size_t>(height) *
                       static_cast<std::size_t>(width), 0.0f);
    im.mask.assign(static_cast<std::size_t>(height) * static_cast<std::size_t>(width), 0);
    return im;
  }
  [[nodiscard]] std::size_t pixels() const {
    return static_cast<std::size_t>(width) * static_cast<std::size_t>(height);
  }
  [[nodiscard]] std::size_t index(int c, int y, int x) const {
    return (static_cast<std::size_t>(c) * static_cast<std::size_t>(height) + static_cast<std::size_t>(y)) *
               static_cast<std::size_t>(width) + static_cast<std::size_t>(x);
  }
  [[nodiscard]] float at(int c, int y, int x) const { return data[index(c, y, x)]; }
  float& at(int c, int y, int x) { return data[index(c, y, x)]; }
  [[nodiscard]] bool covered(int y, int x) const {
    return mask[static_cast<std::size_t>(y) * static_cast<std::size_t>(width) + static_cast<std::size_t>(x)] != 0;
  }
  /// Pointer to the first value of channel c (height·width floats).
  [[nodiscard]] const float* plane(int c) const { return data.data() + index(c, 0, 0); }
  float* plane(int c) { return data.data() + index(c, 0, 0); }
};

}  // namespace rmorph::param
