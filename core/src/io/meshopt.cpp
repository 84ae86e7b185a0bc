// EXT_meshopt_compression's attribute codec (see meshopt.hpp): the decoder from the specification's
// Appendix A, the encoder through libmeshoptimizer where the build has it.
#include "meshopt.hpp"

#include <algorithm>
#include <string>

#if RMORPH_HAVE_MESHOPT
#include <meshoptimizer.h>
#endif

namespace rmorph::io::meshopt {
namespace {

constexpr std::uint8_t kHeaderV0 = 0xa0;
constexpr std::size_t kTailMin = 32;  // the tail block: the baseline element, padded to 32 bytes

std::uint8_t unzigzag(std::uint8_t v) {
  return static_cast<std::uint8_t>((v & 1) != 0 ? ~(v >> 1) : (v >> 1));
}

/// Reads one group's 16 byte deltas (still zigzag-coded) in `mode` (0..3) from [*p, end).
bool read_group(int mode, const std::uint8_t** p, const std::uint8_t* end, std::uint8_t out[16]) {
  const std::uint8_t* s = *p;
  switch (mode) {
    case 0:
      std::fill(out, out + 16, std::uint8_t{0});
      return true;
    case 3:
      if (end - s < 16) return false;
      std::copy(s, s + 16, out);
      *p = s + 16;
      return true;
    default: {
      // 2-bit (mode 1: 4 bytes of codes) or 4-bit (mode 2: 8 bytes), most significant bits first; the
      // all-ones code is a sentinel whose delta follows as one full byte after the codes.
      const int bits = mode == 1 ? 2 : 4;
      const std::size_t code_bytes = mode == 1 ? 4 : 8;
      if (static_cast<std::size_t>(end - s) < code_bytes) return false;
      const std::uint8_t* extra = s + code_bytes;
      const int per_byte = 8 / bits;
      const std::uint8_t sentinel = static_cast<std::uint8_t>((1 << bits) - 1);
      for (int i = 0; i < 16; ++i) {
        const int shift = 8 - bits * (i % per_byte + 1);
        std::uint8_t v = static_cast<std::uint8_t>((s[i / per_byte] >> shift) & sentinel);
        if (v == sentinel) {
          if (extra >= end) return false;
          v = *extra++;
        }
        out[i] = v;
      }
      *p = extra;
      return true;
    }
  }
}

}  // namespace

Status decode_attributes(std::span<const std::uint8_t> stream, std::size_t count, std::size_t stride,
                         std::vector<std::uint8_t>* out) {
  if (stride < 4 || stride > 256 || stride % 4 != 0) {
    return invalid_data("meshopt stream: byteStride " + std::to_string(stride) + " is not a multiple of 4 in 4..256");
  }
  const std::size_t tail = std::max(stride, kTailMin);
  if (stream.size() < 1 + tail) return invalid_data("meshopt stream: " + std::to_string(stream.size()) + " bytes is too short");
  if ((stream[0] & 0xf0) != kHeaderV0) return invalid_data("meshopt stream: not an attribute stream (header byte)");
  if (stream[0] != kHeaderV0) {
    return unsupported("meshopt stream: attribute stream version " + std::to_string(stream[0] & 0x0f) +
                       " is newer than this rmorph reads (0)");
  }
  if (count > (std::size_t{1} << 31) / stride) return invalid_data("meshopt stream: too many elements");
  out->assign(count * stride, 0);
  const std::uint8_t* p = stream.data() + 1;
  const std::uint8_t* end = stream.data() + stream.size() - tail;
  std::uint8_t last[256];
  std::copy(stream.end() - static_cast<std::ptrdiff_t>(stride), stream.end(), last);
  const std::size_t max_block = std::min<std::size_t>((8192 / stride) & ~std::size_t{15}, 256);
  std::uint8_t deltas[256];
  for (std::size_t first = 0; first < count; first += max_block) {
    const std::size_t block = std::min(count - first, max_block);
    const std::size_t groups = (block + 15) / 16;
    const std::size_t header_bytes = (groups + 3) / 4;
    for (std::size_t k = 0; k < stride; ++k) {
      if (static_cast<std::size_t>(end - p) < header_bytes) return invalid_data("meshopt stream: ends inside a block");
      const std::uint8_t* header = p;
      p += header_bytes;
      for (std::size_t g = 0; g < groups; ++g) {
        const int mode = (header[g / 4] >> (2 * (g % 4))) & 3;
        if (!read_group(mode, &p, end, deltas + 16 * g)) return invalid_data("meshopt stream: ends inside a group");
      }
      std::uint8_t v = last[k];
      std::uint8_t* dst = out->data() + first * stride + k;
      for (std::size_t i = 0; i < block; ++i) {
        v = static_cast<std::uint8_t>(v + unzigzag(deltas[i]));
        dst[i * stride] = v;
      }
      last[k] = v;
    }
  }
  if (p != end) return invalid_data("meshopt stream: " + std::to_string(end - p) + " bytes left over before the tail");
  return ok_status();
}

bool can_encode() { return RMORPH_HAVE_MESHOPT != 0; }

StatusOr<std::vector<std::uint8_t>> encode_attributes(std::span<const std::uint8_t> elements, std::size_t count,
                                                      std::size_t stride) {
  if (stride < 4 || stride > 256 || stride % 4 != 0 || elements.size() != count * stride) {
    return invalid_argument("meshopt: bad element size or count");
  }
#if RMORPH_HAVE_MESHOPT
  meshopt_encodeVertexVersion(0);  // the stream version the extension specifies (and decode_attributes reads)
  std::vector<std::uint8_t> out(meshopt_encodeVertexBufferBound(count, stride));
  const std::size_t n = meshopt_encodeVertexBuffer(out.data(), out.size(), elements.data(), count, stride);
  if (n == 0) return internal_error("meshopt: the encoder failed");
  out.resize(n);
  return out;
#else
  return unsupported("EXT_meshopt_compression encoding is not available in this build (no libmeshoptimizer)");
#endif
}

}  // namespace rmorph::io::meshopt
