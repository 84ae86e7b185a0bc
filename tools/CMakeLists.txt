# The rmorph command line (native only) and the command that makes the embedded default model.
add_executable(rmorph
  cli/main.cpp
  cli/terminal_progress.cpp
  cli/cmd_info.cpp
  cli/cmd_default_model.cpp
  cli/cmd_synth.cpp
  cli/cmd_build.cpp
  cli/cmd_fit.cpp
  cli/cmd_correspond.cpp
  cli/cmd_convert.cpp
  cli/cmd_train.cpp
  cli/cmd_eval.cpp
  cli/cmd_statismo.cpp
)
target_link_libraries(rmorph PRIVATE rmorph::statismo rmorph::io rmorph::core CLI11::CLI11 rmorph::json rmorph_options)
# The default model's source, in the repository (tools/default-model/README.md: ICT-FaceKit's face, packed).
set(RMORPH_DEFAULT_ASSET "${PROJECT_SOURCE_DIR}/tools/default-model/ict_face.bin")
target_compile_definitions(rmorph PRIVATE
  RMORPH_DEFAULT_ICT="${PROJECT_SOURCE_DIR}/../shared/data/ict-face/ict_face_identity.bin"
  RMORPH_DEFAULT_ASSET="${RMORPH_DEFAULT_ASSET}")

# The default model and the held-out partial example the page opens with, made by the project's own code
# at build time (DESIGN.md: the page needs no input). `web/` takes them from here.
set(RMORPH_DEFAULT_MODEL "${CMAKE_BINARY_DIR}/assets/default_model.glb")
set(RMORPH_DEFAULT_EXAMPLE "${CMAKE_BINARY_DIR}/assets/default_example.ply")
add_custom_command(
  OUTPUT "${RMORPH_DEFAULT_MODEL}" "${RMORPH_DEFAULT_EXAMPLE}"
  COMMAND "${CMAKE_COMMAND}" -E make_directory "${CMAKE_BINARY_DIR}/assets"
  COMMAND rmorph default-model --out "${RMORPH_DEFAULT_MODEL}" --example "${RMORPH_DEFAULT_EXAMPLE}"
  DEPENDS rmorph "${RMORPH_DEFAULT_ASSET}"
  COMMENT "Making the default model"
  VERBATIM)
add_custom_target(rmorph_default_model ALL DEPENDS "${RMORPH_DEFAULT_MODEL}" "${RMORPH_DEFAULT_EXAMPLE}")
# GLBs that rmorph writes, for the Khronos validator and three.js in tests/wasm/module.test.mjs: the
# example as a coloured mesh GLB, the same Draco-compressed, the default model Draco-compressed, and a
# textured OBJ (tests/data/textured_quad.obj) as a textured GLB.
# Also the default model as statismo 0.9 (`rmorph export`), which the node and browser tests open through
# h5wasm as a user's .h5 would be.
set(RMORPH_WRITTEN_GLBS "${CMAKE_BINARY_DIR}/assets/example_colors.glb" "${CMAKE_BINARY_DIR}/assets/example_draco.glb"
                        "${CMAKE_BINARY_DIR}/assets/model_draco.glb" "${CMAKE_BINARY_DIR}/assets/default_model.h5"
                        "${CMAKE_BINARY_DIR}/assets/textured_quad.glb")
add_custom_command(
  OUTPUT ${RMORPH_WRITTEN_GLBS}
  COMMAND rmorph convert "${RMORPH_DEFAULT_EXAMPLE}" "${CMAKE_BINARY_DIR}/assets/example_colors.glb"
  COMMAND rmorph convert "${RMORPH_DEFAULT_EXAMPLE}" "${CMAKE_BINARY_DIR}/assets/example_draco.glb" --draco
  COMMAND rmorph convert "${RMORPH_DEFAULT_MODEL}" "${CMAKE_BINARY_DIR}/assets/model_draco.glb" --draco
  COMMAND rmorph export --model "${RMORPH_DEFAULT_MODEL}" --out "${CMAKE_BINARY_DIR}/assets/default_model.h5"
  COMMAND rmorph convert "${PROJECT_SOURCE_DIR}/tests/data/textured_quad.obj" "${CMAKE_BINARY_DIR}/assets/textured_quad.glb"
  DEPENDS rmorph "${RMORPH_DEFAULT_MODEL}" "${RMORPH_DEFAULT_EXAMPLE}" "${PROJECT_SOURCE_DIR}/tests/data/textured_quad.obj"
  COMMENT "Writing the GLBs the glTF validator checks"
  VERBATIM)
add_custom_target(rmorph_written_glbs ALL DEPENDS ${RMORPH_WRITTEN_GLBS})
# Ordered after the default model's own target, so that the Makefile generator's copy of its rule in this
# target finds the model made and does not train it a second time in parallel.
add_dependencies(rmorph_written_glbs rmorph_default_model)

if(RMORPH_BUILD_TESTS)
  add_subdirectory(cli/tests)
endif()

# Benchmarks (Google Benchmark): ratios against a baseline measured in the same process.
find_package(benchmark QUIET)
if(benchmark_FOUND)
  add_executable(rmorph_bench bench/bench_reconstruct.cpp)
  add_executable(rmorph_bench_model bench/bench_model.cpp)
  target_link_libraries(rmorph_bench_model PRIVATE rmorph::core benchmark::benchmark rmorph_options)
  set_target_properties(rmorph_bench_model PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}/bench")
  target_link_libraries(rmorph_bench PRIVATE rmorph::core benchmark::benchmark rmorph_options)
  set_target_properties(rmorph_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}/bench")
  add_executable(rmorph_bench_synth bench/bench_synth.cpp)
  target_link_libraries(rmorph_bench_synth PRIVATE rmorph::io rmorph::core benchmark::benchmark rmorph_options)
  set_target_properties(rmorph_bench_synth PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}/bench")
  add_executable(rmorph_bench_param bench/bench_param.cpp)
  target_link_libraries(rmorph_bench_param PRIVATE rmorph::core benchmark::benchmark rmorph_options)
  set_target_properties(rmorph_bench_param PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}/bench")
  # The flow against OpenCV's DIS and Farneback: OpenCV is an optional, benchmark-only dependency
  # (tools/setup.sh --bench installs libopencv-dev).
  find_package(OpenCV QUIET COMPONENTS core video)
  if(OpenCV_FOUND)
    add_executable(rmorph_bench_flow bench/bench_flow.cpp)
    target_link_libraries(rmorph_bench_flow PRIVATE rmorph::core benchmark::benchmark ${OpenCV_LIBS} rmorph_options)
    target_include_directories(rmorph_bench_flow SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
    set_target_properties(rmorph_bench_flow PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}/bench")
  endif()
  add_executable(rmorph_bench_io bench/bench_io.cpp)
  target_link_libraries(rmorph_bench_io PRIVATE rmorph::io rmorph::core benchmark::benchmark rmorph_options)
  set_target_properties(rmorph_bench_io PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}/bench")
endif()

# Fitting benchmark (issue 6): a plain timing program, also built to wasm (wasm/CMakeLists.txt).
add_executable(rmorph_bench_fit bench/bench_fit.cpp)
target_link_libraries(rmorph_bench_fit PRIVATE rmorph::core rmorph_options)
set_target_properties(rmorph_bench_fit PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}/bench")
add_executable(rmorph_bench_slider bench/bench_slider.cpp)  # plain timing program too (runs under node)
target_link_libraries(rmorph_bench_slider PRIVATE rmorph::core rmorph_options)
set_target_properties(rmorph_bench_slider PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}/bench")
# Learning benchmark (issue 7): a plain timing program, time per stage of the loop.
add_executable(rmorph_bench_learn bench/bench_learn.cpp)
target_link_libraries(rmorph_bench_learn PRIVATE rmorph::core rmorph_options)
set_target_properties(rmorph_bench_learn PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}/bench")
# The model GLB's target storage (issue 19): sizes, read/write times, quantization error of big models.
add_executable(rmorph_bench_model_file bench/bench_model_file.cpp)
target_link_libraries(rmorph_bench_model_file PRIVATE rmorph::io rmorph::core rmorph_options)
set_target_properties(rmorph_bench_model_file PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}/bench")
# Compactness, generalization, specificity computed apart from core/eval, to check `rmorph eval` (issue 20).
add_executable(rmorph_measure_model bench/measure_model.cpp)
target_link_libraries(rmorph_measure_model PRIVATE rmorph::io rmorph::core rmorph::json rmorph_options)
set_target_properties(rmorph_measure_model PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}/bench")
# How a model fits real scans (issue 17): unit and scale found, matched fraction, scan → fit RMS, landmarks.
add_executable(rmorph_measure_real bench/measure_real.cpp)
target_link_libraries(rmorph_measure_real PRIVATE rmorph::io rmorph::core rmorph::json rmorph_options)
set_target_properties(rmorph_measure_real PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}/bench")
# What a scan's texture image gives the correspondence on real scans (issue 18 item 1).
add_executable(rmorph_measure_texture bench/measure_texture.cpp)
target_link_libraries(rmorph_measure_texture PRIVATE rmorph::io rmorph::core rmorph::json rmorph_options)
set_target_properties(rmorph_measure_texture PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}/bench")
# `rmorph fit` on real scans (issue 17): its median time against the fit without the two-round screening
# and the threaded steps, in the same process.
add_executable(rmorph_bench_fit_real bench/bench_fit_real.cpp)
target_link_libraries(rmorph_bench_fit_real PRIVATE rmorph::io rmorph::core rmorph_options)
set_target_properties(rmorph_bench_fit_real PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}/bench")
# Closest-point queries (the index alignment, fitting and evaluation share): per query, near and far,
# against trying every triangle in the same process.
add_executable(rmorph_bench_surface_index bench/bench_surface_index.cpp)
target_link_libraries(rmorph_bench_surface_index PRIVATE rmorph::io rmorph::core rmorph_options)
set_target_properties(rmorph_bench_surface_index PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}/bench")
# Correspondence measurement (issue 9): every method against the generator's truth, and the flow against
# the true flow (not a timing program).
add_executable(rmorph_bench_correspond bench/bench_correspond.cpp)
target_link_libraries(rmorph_bench_correspond PRIVATE rmorph::io rmorph::core rmorph_options)
target_compile_definitions(rmorph_bench_correspond PRIVATE
  RMORPH_DEFAULT_ICT="${PROJECT_SOURCE_DIR}/../shared/data/ict-face/ict_face_identity.bin")
set_target_properties(rmorph_bench_correspond PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}/bench")
# The shape-only refinement after the fit (issue 18): its time at 50,000 vertices against the fit's.
add_executable(rmorph_bench_refine bench/bench_refine.cpp)
target_link_libraries(rmorph_bench_refine PRIVATE rmorph::core rmorph_options)
set_target_properties(rmorph_bench_refine PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}/bench")
