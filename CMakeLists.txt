# rmorph: regularized 3D morphable models. One C++20 core, built natively (the rmorph CLI, tests,
# benchmarks) and to WebAssembly (the node test module and the page's ES module). See README.md.
cmake_minimum_required(VERSION 3.25)
project(rmorph VERSION 0.1.0 LANGUAGES CXX)

# Options default to "am I the top-level project" (libigl's habit), so rmorph can be added as a subdirectory.
string(COMPARE EQUAL "${CMAKE_SOURCE_DIR}" "${PROJECT_SOURCE_DIR}" RMORPH_TOP_LEVEL)
option(RMORPH_BUILD_TESTS "Build the Catch2 test suite" ${RMORPH_TOP_LEVEL})
option(RMORPH_BUILD_TOOLS "Build the rmorph CLI and benchmarks (native only)" ${RMORPH_TOP_LEVEL})
option(RMORPH_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer (native)" OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

list(APPEND CMAKE_MODULE_PATH "${PROJECT_SOURCE_DIR}/cmake")
include(RmorphDependencies)   # rmorph::eigen, rmorph::json, rmorph::tinygltf, rmorph::catch2, rmorph::cli11
include(RmorphWarnings)       # rmorph_options: warnings, sanitizers, wasm SIMD (an INTERFACE target)

if(RMORPH_BUILD_TESTS)
  enable_testing()  # before tools/, which adds the CLI contract test
endif()

add_subdirectory(core)
if(EMSCRIPTEN)
  add_subdirectory(wasm)
endif()
if(RMORPH_BUILD_TOOLS AND NOT EMSCRIPTEN)
  add_subdirectory(tools)
endif()
if(RMORPH_BUILD_TESTS)
  add_subdirectory(tests)
endif()
