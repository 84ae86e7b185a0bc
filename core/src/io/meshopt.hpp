// The attribute codec of EXT_meshopt_compression (glTF extension, Khronos registry: "Appendix A:
// Bitstream, Mode 0: attributes"; version 0 of the stream, header byte 0xa0): byte-wise deltas between
// consecutive elements, zigzag-coded, in blocks of up to 256 elements and groups of 16 with 0-, 2-, 4- or
// 8-bit codes. Used for the model GLB's morph targets (model_file.cpp).
//
// The decoder is rmorph's own, written from the specification: it runs natively and in wasm and checks
// every read against the stream's end (an untrusted file). The encoder is Debian's libmeshoptimizer
// (natively only; the reference implementation by the extension's authors), asked for stream version 0.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "rmorph/common/status.hpp"

namespace rmorph::io::meshopt {

/// Decodes `count` elements of `stride` bytes (4..256, a multiple of 4) from `stream` into `out`
/// (count·stride bytes, resized). Errors (kInvalidData): a stride out of range, a header that is not
/// 0xa0 (kUnsupported for a newer stream version), a stream that ends early or has bytes left over.
Status decode_attributes(std::span<const std::uint8_t> stream, std::size_t count, std::size_t stride,
                         std::vector<std::uint8_t>* out);

/// Whether this build can encode (native builds with libmeshoptimizer).
bool can_encode();

/// Encodes `count` elements of `stride` bytes. kUnsupported where can_encode() is false.
StatusOr<std::vector<std::uint8_t>> encode_attributes(std::span<const std::uint8_t> elements, std::size_t count,
                                                      std::size_t stride);

}  // namespace rmorph::io::meshopt
