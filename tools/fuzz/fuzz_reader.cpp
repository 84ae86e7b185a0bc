// libFuzzer harness for rmorph's readers (clang -fsanitize=fuzzer,address; tools/fuzz/run.sh builds and
// runs it). RMORPH_FUZZ_READER picks the reader: 1 PLY, 2 OBJ, 3 STL, 4 glTF mesh, 5 model GLB, 6 statismo
// HDF5 (libhdf5 on an in-memory image, then the conversion to a model), 0 the read_mesh_bytes dispatcher. Every input must end in a mesh that passes mesh::validate or in a Status
// whose message starts with the file name; anything else aborts (a finding).
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <span>
#include <string>

#include "rmorph/io/gltf.hpp"
#include "rmorph/io/mesh_io.hpp"
#include "rmorph/io/model_file.hpp"
#include "rmorph/io/obj.hpp"
#include "rmorph/io/ply.hpp"
#include "rmorph/io/statismo.hpp"
#include "rmorph/io/stl.hpp"

#ifndef RMORPH_FUZZ_READER
#define RMORPH_FUZZ_READER 0
#endif

namespace {

void check(const rmorph::Status& s, const std::string& name) {
  if (s.ok()) return;
  const std::string& m = s.message();
  if (m.rfind(name + ": ", 0) != 0 || m.find('\n') != std::string::npos) {
    std::fprintf(stderr, "unclean message: %s\n", m.c_str());
    std::abort();
  }
}

template <typename T>
void check_mesh(const rmorph::StatusOr<T>& r, const std::string& name, const rmorph::io::MeshReadOptions& o) {
  if (r.ok()) {
    if (!rmorph::mesh::validate(*r, o.validate).ok()) std::abort();
    return;
  }
  check(r.status(), name);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::span<const std::uint8_t> bytes(data, size);
  rmorph::io::MeshReadOptions options;
  options.max_elements = 1'000'000;
#if RMORPH_FUZZ_READER == 1
  rmorph::io::PlyReadOptions ply;
  ply.max_elements = options.max_elements;
  check_mesh(rmorph::io::read_ply_bytes(bytes, "f.ply", ply), "f.ply", options);
#elif RMORPH_FUZZ_READER == 2
  check_mesh(rmorph::io::read_obj_bytes(bytes, "f.obj", options), "f.obj", options);
#elif RMORPH_FUZZ_READER == 3
  check_mesh(rmorph::io::read_stl_bytes(bytes, "f.stl", options), "f.stl", options);
#elif RMORPH_FUZZ_READER == 4
  check_mesh(rmorph::io::read_gltf_mesh_bytes(bytes, "f.glb", options), "f.glb", options);
#elif RMORPH_FUZZ_READER == 5
  const auto m = rmorph::io::model_from_glb(bytes, "f.glb");
  if (!m.ok()) check(m.status(), "f.glb");
#elif RMORPH_FUZZ_READER == 6
  // libhdf5 reads in a child process (statismo_hdf5.cpp): its crashes on corrupt files are one message;
  // a child that failed otherwise (rmorph's own code under the sanitizers) is kInternal, a finding.
  const auto m = rmorph::io::statismo_from_bytes(bytes, "f.h5");
  if (m.ok()) {
    if (!m->check().ok()) std::abort();
  } else {
    if (m.status().code() == rmorph::StatusCode::kInternal) {
      std::fprintf(stderr, "internal error: %s\n", m.status().message().c_str());
      std::abort();
    }
    check(m.status(), "f.h5");
  }
#else
  check_mesh(rmorph::io::read_mesh_bytes(bytes, "f", options), "f", options);
#endif
  return 0;
}
