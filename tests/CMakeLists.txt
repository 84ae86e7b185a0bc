# One Catch2 suite (tests/<module>/test_*.cpp mirroring core/), built natively and to wasm. Natively each
# test case is a CTest test; under Emscripten the whole suite runs under node (NODERAWFS gives it the real
# file system, so the same data files and temporary files work).
set(RMORPH_TEST_SOURCES
  catch_main.cpp
  common/test_status.cpp
  common/test_toolchain.cpp
  mesh/test_mesh.cpp
  mesh/test_texture.cpp
  model/test_linear_model.cpp
  model/test_morphable_model.cpp
  model/test_synthesizer.cpp
  model/test_ppca.cpp
  eval/test_model_metrics.cpp
  io/test_file.cpp
  io/test_ply.cpp
  io/test_model_file.cpp
  io/test_mesh_formats.cpp
  io/test_bad_input.cpp
  io/test_fuzz.cpp
  io/test_files_in_parts.cpp
  io/test_meshopt.cpp
  synth/test_simple_face.cpp
  synth/test_scan.cpp
  synth/test_textured_scan.cpp
  eval/test_correspondence.cpp
  eval/test_surface_distance.cpp
  fit/test_fit.cpp
  fit/test_correspond.cpp
  fit/test_refine.cpp
  param/test_cylinder.cpp
  align/test_align.cpp
  flow/test_pyramid.cpp
  flow/test_flow.cpp
  learn/test_learn.cpp
)
add_executable(rmorph_tests ${RMORPH_TEST_SOURCES})
target_link_libraries(rmorph_tests PRIVATE rmorph::io rmorph::core rmorph::catch2 rmorph_options)
target_include_directories(rmorph_tests PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}"
                           "${PROJECT_SOURCE_DIR}/core/src/io")  # io/test_meshopt.cpp: the private codec
target_compile_definitions(rmorph_tests PRIVATE
  RMORPH_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data"
  RMORPH_TEST_TMP_DIR="${CMAKE_CURRENT_BINARY_DIR}/tmp"
  RMORPH_ICT_PATH="${PROJECT_SOURCE_DIR}/../shared/data/ict-face/ict_face_identity.bin"
  RMORPH_DEFAULT_ASSET="${PROJECT_SOURCE_DIR}/tools/default-model/ict_face.bin")
set_source_files_properties(io/test_files_in_parts.cpp PROPERTIES
  COMPILE_DEFINITIONS RMORPH_SHARED_SCANS_DIR="${PROJECT_SOURCE_DIR}/../shared/data/scans")
file(MAKE_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}/tmp")
if(NOT EMSCRIPTEN)
  # Statismo HDF5 files (libhdf5): native only; the test writes its files with raw libhdf5 calls.
  target_sources(rmorph_tests PRIVATE io/test_statismo.cpp)
  target_link_libraries(rmorph_tests PRIVATE rmorph::statismo HDF5::HDF5 meshoptimizer::meshoptimizer)
  set_source_files_properties(io/test_statismo.cpp PROPERTIES
    COMPILE_DEFINITIONS RMORPH_SHARED_STATISMO_DIR="${PROJECT_SOURCE_DIR}/../shared/data/statismo")
endif()

if(EMSCRIPTEN)
  target_link_options(rmorph_tests PRIVATE -sNODERAWFS=1 -sALLOW_MEMORY_GROWTH=1 -sEXIT_RUNTIME=1
                                           -sENVIRONMENT=node -fexceptions)
  target_compile_options(rmorph_tests PRIVATE -fexceptions)
  add_test(NAME rmorph_tests_wasm COMMAND rmorph_tests)
else()
  # A case whose data is absent (../shared/data) says "skipped: …" in a Catch2 WARN: CTest reports it
  # as Skipped, not Passed.
  # --warn NoTests: a name the discovery mangles (CMake splits it at ";") matches no case and fails
  # instead of passing having run nothing.
  catch_discover_tests(rmorph_tests TEST_PREFIX "native: " EXTRA_ARGS --warn NoTests
                       PROPERTIES SKIP_REGULAR_EXPRESSION "skipped: ")
endif()
