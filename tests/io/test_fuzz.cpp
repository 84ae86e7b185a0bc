// Deterministic mutation fuzzing of every mesh reader (PLY, OBJ, STL, glTF/GLB with and without Draco)
// and of the model reader: truncations, bit flips, extreme bytes, huge 32-bit counts, huge decimal
// numbers, deleted and repeated chunks, and random bytes behind each format's magic. Each case must end
// in either a mesh that passes mesh::validate or one clean Status: one line starting with the file name.
// Nothing may crash, hang or exhaust memory (the suite also runs under ASan/UBSan in native-debug). The
// libFuzzer harnesses for longer runs are in tools/fuzz/.
#include <catch2/catch.hpp>

#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "io/io_test_meshes.hpp"
#include "rmorph/io/gltf.hpp"
#include "rmorph/io/mesh_io.hpp"
#include "rmorph/io/model_file.hpp"
#include "rmorph/io/obj.hpp"
#include "rmorph/io/ply.hpp"
#include "rmorph/io/stl.hpp"

namespace {

using Bytes = std::vector<std::uint8_t>;
using rmorph::test::bytes_of;

struct Seed {
  std::string name;  ///< with the extension the dispatcher may use
  Bytes bytes;
};

std::vector<Seed> seeds() {
  const rmorph::mesh::Mesh small = rmorph::test::grid(4, true);
  const rmorph::mesh::Mesh plain = rmorph::test::octahedron(false);
  std::vector<Seed> s;
  rmorph::io::PlyWriteOptions ascii;
  ascii.format = rmorph::io::PlyFormat::kAscii;
  s.push_back({"f.ply", *rmorph::io::write_ply_bytes(small)});
  s.push_back({"f.ply", *rmorph::io::write_ply_bytes(plain, ascii)});
  s.push_back({"f.obj", bytes_of(*rmorph::io::write_obj_text(small))});
  s.push_back({"f.obj", bytes_of("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 1\nvn 0 0 1\n"
                                 "usemtl a\nf 1/1/1 2/2/1 3/1/1 4/2/1\nf -4//1 -2//1 -1//1\n")});
  s.push_back({"f.stl", rmorph::test::binary_stl(plain)});
  s.push_back({"f.stl", bytes_of(rmorph::test::ascii_stl(plain))});
  s.push_back({"f.glb", *rmorph::io::mesh_to_glb(small)});
#ifndef __EMSCRIPTEN__  // Draco is native only
  rmorph::io::GlbWriteOptions draco;
  draco.draco = true;
  s.push_back({"f.glb", *rmorph::io::mesh_to_glb(small, 1.0, draco)});
#endif
  s.push_back({"f.gltf", bytes_of(rmorph::test::triangle_gltf())});
  return s;
}

/// One mutation of `in`, chosen by `kind`.
Bytes mutate(const Bytes& in, int kind, std::mt19937& rng) {
  Bytes b = in;
  const auto pick = [&](std::size_t n) { return n == 0 ? std::size_t{0} : std::uniform_int_distribution<std::size_t>(0, n - 1)(rng); };
  switch (kind) {
    case 0:  // truncation
      b.resize(pick(b.size()));
      break;
    case 1: {  // 1..8 bit flips
      const int flips = 1 + static_cast<int>(pick(8));
      for (int i = 0; i < flips && !b.empty(); ++i) b[pick(b.size())] ^= static_cast<std::uint8_t>(1u << pick(8));
      break;
    }
    case 2: {  // extreme bytes
      static const std::uint8_t kExtreme[] = {0x00, 0xFF, 0x7F, 0x80, '-', '9', '\n', ' '};
      const int n = 1 + static_cast<int>(pick(4));
      for (int i = 0; i < n && !b.empty(); ++i) b[pick(b.size())] = kExtreme[pick(sizeof(kExtreme))];
      break;
    }
    case 3: {  // a huge 32-bit count at a 4-byte-aligned offset (binary headers, GLB lengths, STL count)
      static const std::uint32_t kHuge[] = {0xFFFFFFFFu, 0x7FFFFFFFu, 0x80000000u, 0x10000000u, 0x00FFFFFFu};
      if (b.size() >= 4) {
        const std::size_t at = pick(b.size() / 4) * 4;
        const std::uint32_t v = kHuge[pick(5)];
        for (int k = 0; k < 4; ++k) b[at + static_cast<std::size_t>(k)] = static_cast<std::uint8_t>(v >> (8 * k));
      }
      break;
    }
    case 4: {  // a decimal number replaced by a huge or negative one (text counts and indices)
      static const char* kNumbers[] = {"4294967296", "99999999999999999999", "-2147483649", "1e400", "nan", "-0", "2147483647"};
      std::vector<std::size_t> digits;
      for (std::size_t i = 0; i < b.size(); ++i) {
        if (b[i] >= '0' && b[i] <= '9' && (i == 0 || b[i - 1] < '0' || b[i - 1] > '9')) digits.push_back(i);
      }
      if (digits.empty()) break;
      const std::size_t at = digits[pick(digits.size())];
      std::size_t end = at;
      while (end < b.size() && b[end] >= '0' && b[end] <= '9') ++end;
      const std::string num = kNumbers[pick(7)];
      b.erase(b.begin() + static_cast<std::ptrdiff_t>(at), b.begin() + static_cast<std::ptrdiff_t>(end));
      b.insert(b.begin() + static_cast<std::ptrdiff_t>(at), num.begin(), num.end());
      break;
    }
    case 5: {  // delete a chunk
      if (b.size() < 2) break;
      const std::size_t at = pick(b.size());
      const std::size_t len = 1 + pick(std::min<std::size_t>(64, b.size() - at));
      b.erase(b.begin() + static_cast<std::ptrdiff_t>(at), b.begin() + static_cast<std::ptrdiff_t>(std::min(b.size(), at + len)));
      break;
    }
    case 6: {  // repeat a chunk
      if (b.empty()) break;
      const std::size_t at = pick(b.size());
      const std::size_t len = 1 + pick(std::min<std::size_t>(64, b.size() - at));
      const Bytes chunk(b.begin() + static_cast<std::ptrdiff_t>(at), b.begin() + static_cast<std::ptrdiff_t>(at + len));
      b.insert(b.begin() + static_cast<std::ptrdiff_t>(at), chunk.begin(), chunk.end());
      break;
    }
    default: {  // the first bytes (the magic) kept, random bytes after
      const std::size_t keep = std::min<std::size_t>(b.size(), pick(96));
      b.resize(keep);
      const std::size_t extra = pick(512);
      for (std::size_t i = 0; i < extra; ++i) b.push_back(static_cast<std::uint8_t>(rng() & 0xFFu));
      break;
    }
  }
  return b;
}

void check_result(const rmorph::StatusOr<rmorph::mesh::Mesh>& r, const std::string& name, rmorph::io::MeshReadOptions const& o) {
  if (r.ok()) {
    CHECK(rmorph::mesh::validate(*r, o.validate).ok());
    return;
  }
  const std::string& m = r.status().message();
  const bool clean = m.rfind(name + ": ", 0) == 0 && m.size() > name.size() + 2 && m.find('\n') == std::string::npos;
  if (!clean) FAIL("unclean message: " << m);
}

TEST_CASE("mutation fuzzing: every reader ends in a valid mesh or a clean Status", "[io][fuzz]") {
  const std::vector<Seed> all = seeds();
  std::mt19937 rng(20261214u);
  constexpr int kPerSeed = 400;
  int cases = 0;
  int accepted = 0;
  rmorph::io::MeshReadOptions options;
  options.max_elements = 1'000'000;  // a mutated count below this must still be refused by the byte check
  for (const Seed& seed : all) {
    CAPTURE(seed.name);
    for (int i = 0; i < kPerSeed; ++i) {
      const int kind = i % 8;
      const Bytes b = mutate(seed.bytes, kind, rng);
      CAPTURE(i, kind, b.size());
      const auto r = rmorph::io::read_mesh_bytes(b, seed.name, options);
      check_result(r, seed.name, options);
      accepted += r.ok() ? 1 : 0;
      // The format's own reader too (the dispatcher may have chosen another one after the mutation).
      const std::string ext = seed.name.substr(seed.name.find('.') + 1);
      if (ext == "obj") check_result(rmorph::io::read_obj_bytes(b, seed.name, options), seed.name, options);
      if (ext == "stl") check_result(rmorph::io::read_stl_bytes(b, seed.name, options), seed.name, options);
      if (ext == "glb" || ext == "gltf") {
        check_result(rmorph::io::read_gltf_mesh_bytes(b, seed.name, options), seed.name, options);
        const auto model = rmorph::io::model_from_glb(b, seed.name);
        REQUIRE_FALSE(model.ok());  // a mesh GLB is never a model
        CHECK(model.status().message().rfind(seed.name + ": ", 0) == 0);
      }
      ++cases;
    }
  }
  // Pure random bytes under every name.
  for (const char* name : {"r.ply", "r.obj", "r.stl", "r.glb", "r.bin"}) {
    for (int i = 0; i < 60; ++i) {
      Bytes b(static_cast<std::size_t>(rng() % 2048));
      for (auto& v : b) v = static_cast<std::uint8_t>(rng() & 0xFFu);
      check_result(rmorph::io::read_mesh_bytes(b, name, options), name, options);
      ++cases;
    }
  }
  CHECK(cases >= 3000);
  // Some mutations are harmless (a flipped bit in a coordinate): the readers are not refusing everything.
  CHECK(accepted > 0);
}

}  // namespace
