// EXT_meshopt_compression's attribute codec (core/src/io/meshopt.hpp): rmorph's decoder against a stream
// built by hand from the specification's example (Appendix A), natively and in wasm; natively also
// against libmeshoptimizer's own decoder on streams its encoder wrote, and on broken streams.
#include <catch2/catch.hpp>
#include <cstdint>
#include <random>
#include <vector>

#include "meshopt.hpp"
#ifndef __EMSCRIPTEN__
#include <meshoptimizer.h>
#endif

namespace {

namespace meshopt = rmorph::io::meshopt;
using rmorph::StatusCode;

TEST_CASE("meshopt: a stream built from the specification's example decodes to its deltas", "[io][meshopt]") {
  // 16 elements of 4 bytes: byte 0 in 4-bit sentinel coding with the specification's example bytes,
  // bytes 1..3 all-zero groups; the tail's baseline element (the last 4 of 32 bytes) is {100, 7, 8, 9}.
  std::vector<std::uint8_t> s = {0xa0};
  s.push_back(0x02);  // byte 0: one group, mode 2
  for (const std::uint8_t b : {0x17, 0x5f, 0xf0, 0xbc, 0x77, 0xa9, 0x21, 0x00, 0x34, 0xb5}) s.push_back(b);
  for (int k = 1; k < 4; ++k) s.push_back(0x00);  // bytes 1..3: one group each, mode 0
  for (int i = 0; i < 28; ++i) s.push_back(0);
  for (const std::uint8_t b : {100, 7, 8, 9}) s.push_back(b);
  std::vector<std::uint8_t> out;
  REQUIRE(meshopt::decode_attributes(s, 16, 4, &out).ok());
  const int deltas[16] = {-1, -4, -3, 26, -91, 0, -6, 6, -4, -4, 5, -5, 1, -1, 0, 0};
  int v = 100;
  for (int i = 0; i < 16; ++i) {
    v = (v + deltas[i] + 256) % 256;
    CHECK(out[4 * static_cast<std::size_t>(i)] == v);
    CHECK(out[4 * static_cast<std::size_t>(i) + 1] == 7);
    CHECK(out[4 * static_cast<std::size_t>(i) + 3] == 9);
  }
  // Every shorter stream, and a newer version or another mode's header, is refused without a crash.
  for (std::size_t len = 0; len < s.size(); ++len) {
    std::vector<std::uint8_t> cut(s.begin(), s.begin() + static_cast<std::ptrdiff_t>(len));
    CHECK_FALSE(meshopt::decode_attributes(cut, 16, 4, &out).ok());
  }
  std::vector<std::uint8_t> v1 = s;
  v1[0] = 0xa1;
  CHECK(meshopt::decode_attributes(v1, 16, 4, &out).code() == StatusCode::kUnsupported);
  v1[0] = 0xe1;
  CHECK(meshopt::decode_attributes(v1, 16, 4, &out).code() == StatusCode::kInvalidData);
  CHECK(meshopt::decode_attributes(s, 16, 6, &out).code() == StatusCode::kInvalidData);  // stride not a multiple of 4
  // One header byte covers 4 groups (64 elements): 65 elements need a second one, which this stream lacks.
  CHECK_FALSE(meshopt::decode_attributes(s, 65, 4, &out).ok());
}

#ifndef __EMSCRIPTEN__
TEST_CASE("meshopt: rmorph's decoder agrees with libmeshoptimizer's on its encoder's streams", "[io][meshopt]") {
  std::mt19937 rng(5);
  for (const std::size_t stride : {4u, 8u, 12u, 64u}) {
    for (const std::size_t count : {1u, 15u, 16u, 17u, 300u, 5000u}) {
      CAPTURE(stride, count);
      // Smooth int16 ramps with noise (like quantized morph deltas) and random bytes.
      std::vector<std::uint8_t> data(stride * count);
      std::uniform_int_distribution<int> noise(-3, 3), byte(0, 255);
      for (std::size_t i = 0; i < count; ++i) {
        for (std::size_t k = 0; k < stride; k += 2) {
          const auto x = static_cast<std::uint16_t>(static_cast<int>(i * (k + 1)) + noise(rng));
          data[i * stride + k] = static_cast<std::uint8_t>(x & 0xff);
          data[i * stride + k + 1] = k % 8 == 6 ? static_cast<std::uint8_t>(byte(rng)) : static_cast<std::uint8_t>(x >> 8);
        }
      }
      auto stream = meshopt::encode_attributes(data, count, stride);
      REQUIRE(stream.ok());
      std::vector<std::uint8_t> ours, theirs(data.size());
      REQUIRE(meshopt::decode_attributes(*stream, count, stride, &ours).ok());
      REQUIRE(meshopt_decodeVertexBuffer(theirs.data(), count, stride, stream->data(), stream->size()) == 0);
      CHECK(ours == data);
      CHECK(theirs == data);
      // Corrupted copies: a clean refusal or some bytes, never a crash (the sanitizer build watches the
      // reads); truncated copies: always a refusal.
      for (int trial = 0; trial < 20; ++trial) {
        std::vector<std::uint8_t> bad = *stream;
        bad[1 + static_cast<std::size_t>(rng()) % (bad.size() - 1)] ^= static_cast<std::uint8_t>(1 + rng() % 255);
        (void)meshopt::decode_attributes(bad, count, stride, &ours);
        std::vector<std::uint8_t> cut = *stream;
        cut.resize(static_cast<std::size_t>(rng()) % cut.size());
        CHECK_FALSE(meshopt::decode_attributes(cut, count, stride, &ours).ok());
      }
    }
  }
}
#endif

}  // namespace
