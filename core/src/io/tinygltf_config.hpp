// rmorph's one configuration of tinygltf 2.7 (Debian's header-only copy; JSON through nlohmann), private
// to rmorph_io: include this instead of <tiny_gltf.h>. The macros change what the header declares (the
// TinyGLTF class initialises its image and file-system callbacks from them), so every translation unit
// must see the same set, which is why they live here and only here.
//  - TINYGLTF_NO_STB_IMAGE, TINYGLTF_NO_STB_IMAGE_WRITE: rmorph never decodes or encodes images (the
//    model file has none); the reader installs a no-op image loader instead.
//  - TINYGLTF_NO_EXTERNAL_IMAGE, TINYGLTF_NO_FS: a file is parsed from memory only and never makes
//    tinygltf open another file (an external buffer URI fails with "FS callback[s] not set").
//  - TINYGLTF_NOEXCEPTION: JSON is parsed with nlohmann's non-throwing entry point. Under Emscripten 3.1.6
//    exceptions are thrown but never caught (a throw aborts the module), so nothing here may throw;
//    model_file.cpp also pre-checks the inputs on which tinygltf 2.7 would index out of range or call
//    std::vector::at on an empty vector.
// TINYGLTF_ENABLE_DRACO comes from core/CMakeLists.txt (native builds only, with RMORPH_HAVE_DRACO).
// tinygltf_impl.cpp defines TINYGLTF_IMPLEMENTATION before including this.
#pragma once

#define TINYGLTF_NO_STB_IMAGE
#define TINYGLTF_NO_STB_IMAGE_WRITE
#define TINYGLTF_NO_EXTERNAL_IMAGE
#define TINYGLTF_NO_FS
#define TINYGLTF_NOEXCEPTION

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wunused-parameter"
#pragma GCC diagnostic ignored "-Wmissing-field-initializers"
#pragma GCC diagnostic ignored "-Wpedantic"
#elif defined(__clang__)
#pragma clang diagnostic push
#pragma clang diagnostic ignored "-Wshadow"
#pragma clang diagnostic ignored "-Wunused-parameter"
#pragma clang diagnostic ignored "-Wmissing-field-initializers"
#endif

#include <fstream>  // tinygltf 2.7 still uses std::ofstream in its file writers under TINYGLTF_NO_FS
#include <tiny_gltf.h>

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#elif defined(__clang__)
#pragma clang diagnostic pop
#endif
