# System dependencies, all from Debian packages (TOOLCHAIN.md). Natively they come through find_package.
# Under Emscripten, header-only packages that live directly in /usr/include would put
# `-isystem /usr/include` on the wasm compile and glibc's headers would break it (TOOLCHAIN.md trap 2), so
# their headers are copied into a staging folder of the build tree and wrapped in INTERFACE targets.
find_package(Eigen3 3.4 REQUIRED NO_MODULE)

add_library(rmorph_eigen INTERFACE)
target_link_libraries(rmorph_eigen INTERFACE Eigen3::Eigen)
add_library(rmorph::eigen ALIAS rmorph_eigen)

if(EMSCRIPTEN)
  set(RMORPH_STAGED_INCLUDE "${CMAKE_BINARY_DIR}/staged-include")
  file(MAKE_DIRECTORY "${RMORPH_STAGED_INCLUDE}")
  file(COPY /usr/include/tiny_gltf.h DESTINATION "${RMORPH_STAGED_INCLUDE}")
  file(COPY /usr/include/nlohmann DESTINATION "${RMORPH_STAGED_INCLUDE}")
  file(COPY /usr/include/catch2 DESTINATION "${RMORPH_STAGED_INCLUDE}")
  file(COPY /usr/include/stb/stb_image.h /usr/include/stb/stb_image_write.h DESTINATION "${RMORPH_STAGED_INCLUDE}/stb")
  set(_rmorph_header_include "${RMORPH_STAGED_INCLUDE}")
else()
  find_package(nlohmann_json 3 REQUIRED)
  find_package(draco REQUIRED)
  find_package(meshoptimizer REQUIRED)  # EXT_meshopt_compression encoder (libmeshoptimizer-dev)
  # statismo / Basel Face Model files (libhdf5-dev, serial); FindHDF5 test-compiles a C file.
  enable_language(C)
  find_package(HDF5 REQUIRED COMPONENTS C)
  find_package(CLI11 REQUIRED)
  find_package(Catch2 2 REQUIRED)
  include(Catch)
  # tiny_gltf.h is header-only; the Debian package also ships a shared library built with its own
  # options. rmorph compiles the implementation itself (core/src/io/tinygltf_impl.cpp) with the same
  # options natively and in wasm, so only the header is used.
  find_path(RMORPH_TINYGLTF_DIR tiny_gltf.h REQUIRED)
  set(_rmorph_header_include "${RMORPH_TINYGLTF_DIR}")
endif()

add_library(rmorph_json INTERFACE)
add_library(rmorph::json ALIAS rmorph_json)
add_library(rmorph_tinygltf INTERFACE)
add_library(rmorph::tinygltf ALIAS rmorph_tinygltf)
add_library(rmorph_catch2 INTERFACE)
add_library(rmorph::catch2 ALIAS rmorph_catch2)
if(EMSCRIPTEN)
  target_include_directories(rmorph_json SYSTEM INTERFACE "${_rmorph_header_include}")
  target_include_directories(rmorph_tinygltf SYSTEM INTERFACE "${_rmorph_header_include}")
  target_include_directories(rmorph_catch2 SYSTEM INTERFACE "${_rmorph_header_include}")
else()
  target_link_libraries(rmorph_json INTERFACE nlohmann_json::nlohmann_json)
  target_include_directories(rmorph_tinygltf SYSTEM INTERFACE "${_rmorph_header_include}")
  target_link_libraries(rmorph_tinygltf INTERFACE nlohmann_json::nlohmann_json)
  target_link_libraries(rmorph_catch2 INTERFACE Catch2::Catch2)
endif()
