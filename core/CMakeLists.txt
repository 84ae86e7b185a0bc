# rmorph_core: the algorithms, Eigen only. rmorph_io: file formats (tinygltf; Draco natively).
add_library(rmorph_core STATIC
  src/common/status.cpp
  src/mesh/mesh.cpp
  src/mesh/surface_index.cpp
  src/mesh/scan_matcher.cpp
  src/mesh/submesh.cpp
  src/mesh/texture.cpp
  src/fit/fit.cpp
  src/fit/completion.cpp
  src/fit/correspond.cpp
  src/fit/refine.cpp
  src/model/linear_model.cpp
  src/model/morphable_model.cpp
  src/model/ppca.cpp
  src/model/synthesizer.cpp
  src/eval/model_metrics.cpp
  src/synth/simple_face.cpp
  src/synth/face_class.cpp
  src/synth/scan.cpp
  src/eval/correspondence.cpp
  src/eval/surface_distance.cpp
  src/param/cylinder.cpp
  src/align/similarity.cpp
  src/align/align.cpp
  src/flow/pyramid.cpp
  src/flow/flow.cpp
  src/learn/selection.cpp
  src/learn/learn.cpp
  src/learn/checkpoint.cpp
)
add_library(rmorph::core ALIAS rmorph_core)
target_include_directories(rmorph_core PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/include")
target_link_libraries(rmorph_core PUBLIC rmorph::eigen PRIVATE rmorph_options)
target_compile_features(rmorph_core PUBLIC cxx_std_20)
if(EMSCRIPTEN)
  # The SLP vectoriser stays on for the dense products of linear_model.cpp (s̄ + Cα, the σ² slider's path):
  # without it a 150,528 × 199 float product ran about 2× slower in wasm. The file holds no fixed-size
  # in-place product, the pattern clang 14 miscompiles (cmake/RmorphWarnings.cmake).
  set_source_files_properties(src/model/linear_model.cpp PROPERTIES COMPILE_OPTIONS -fslp-vectorize)
endif()
if(NOT EMSCRIPTEN)
  find_package(Threads REQUIRED)  # model: EM and s̄ + Cα on std::thread natively
  target_link_libraries(rmorph_core PUBLIC Threads::Threads)
endif()

add_library(rmorph_io STATIC
  src/io/file.cpp
  src/io/ply.cpp
  src/io/model_file.cpp
  src/io/tinygltf_impl.cpp
  src/io/gltf_mesh.cpp
  src/io/obj.cpp
  src/io/stl.cpp
  src/io/mesh_io.cpp
  src/io/image_decode.cpp
  src/io/statismo_model.cpp  # statismo content → model (no HDF5: the page fills the content itself)
  src/io/meshopt.cpp         # EXT_meshopt_compression's attribute codec (decoder rmorph's own)
  src/io/gltf_meshopt.cpp
  src/synth/dataset.cpp  # synth's file output: it needs io (PLY, atomic writes)
  src/learn/checkpoint_file.cpp  # learn's checkpoint files: atomic writes
)
add_library(rmorph::io ALIAS rmorph_io)
target_link_libraries(rmorph_io PUBLIC rmorph_core PRIVATE rmorph::tinygltf rmorph::json rmorph_options)
if(NOT EMSCRIPTEN)
  # Natively tinygltf decodes KHR_draco_mesh_compression through Draco (Debian's libdraco-dev).
  target_link_libraries(rmorph_io PRIVATE draco::draco)
  target_compile_definitions(rmorph_io PRIVATE TINYGLTF_ENABLE_DRACO RMORPH_HAVE_DRACO=1)
  # The meshopt encoder (the model GLB's compact targets): Debian's libmeshoptimizer-dev.
  target_link_libraries(rmorph_io PRIVATE meshoptimizer::meshoptimizer)
  target_compile_definitions(rmorph_io PRIVATE RMORPH_HAVE_MESHOPT=1)
else()
  target_compile_definitions(rmorph_io PRIVATE RMORPH_HAVE_MESHOPT=0)
endif()

if(NOT EMSCRIPTEN)
  # rmorph_statismo: statismo / Basel Face Model HDF5 files through libhdf5 (Debian's libhdf5-dev, serial).
  add_library(rmorph_statismo STATIC src/io/statismo_hdf5.cpp)
  add_library(rmorph::statismo ALIAS rmorph_statismo)
  target_link_libraries(rmorph_statismo PUBLIC rmorph_io PRIVATE HDF5::HDF5 rmorph::json rmorph_options)
endif()
