# The wasm module in two flavours (TOOLCHAIN.md trap 6: -sEXPORT_ES6 is broken under node in 3.1.6):
#  rmorph_node: -sMODULARIZE CommonJS factory for node tests (tests/wasm/);
#  rmorph_web:  ES module (export default factory) for the page's worker, -sENVIRONMENT=web,worker.
set(RMORPH_WASM_SOURCES bindings.cpp conversions.cpp model_handle.cpp scan_io.cpp)
set(RMORPH_WASM_LINK --bind -sALLOW_MEMORY_GROWTH=1 -sMODULARIZE=1 -sEXPORT_NAME=createRmorphModule
                     -sFILESYSTEM=0 -sINITIAL_MEMORY=64MB)

add_executable(rmorph_node ${RMORPH_WASM_SOURCES})
target_link_libraries(rmorph_node PRIVATE rmorph::io rmorph::core rmorph_options)
target_link_options(rmorph_node PRIVATE ${RMORPH_WASM_LINK} -sENVIRONMENT=node)

add_executable(rmorph_web ${RMORPH_WASM_SOURCES})
target_link_libraries(rmorph_web PRIVATE rmorph::io rmorph::core rmorph_options)
target_link_options(rmorph_web PRIVATE ${RMORPH_WASM_LINK} -sEXPORT_ES6=1 -sENVIRONMENT=web,worker)

# The repository's package.json says "type": "module"; the node flavours (rmorph_node.js and the test
# suite's rmorph_tests.js) are CommonJS, so the build tree declares itself CommonJS.
file(WRITE "${CMAKE_BINARY_DIR}/package.json" "{ \"type\": \"commonjs\" }\n")


# The fitting benchmark under node (issue 6 asks for the wasm figure): the same source as natively.
add_executable(rmorph_bench_fit_wasm "${PROJECT_SOURCE_DIR}/tools/bench/bench_fit.cpp")
target_link_libraries(rmorph_bench_fit_wasm PRIVATE rmorph::core rmorph_options)
target_link_options(rmorph_bench_fit_wasm PRIVATE -sALLOW_MEMORY_GROWTH=1 -sENVIRONMENT=node -sEXIT_RUNTIME=1)
# The σ² slider benchmark under node (issue 5 asks for the wasm figure and the wasm/native ratio).
add_executable(rmorph_bench_slider_wasm "${PROJECT_SOURCE_DIR}/tools/bench/bench_slider.cpp")
target_link_libraries(rmorph_bench_slider_wasm PRIVATE rmorph::core rmorph_options)
target_link_options(rmorph_bench_slider_wasm PRIVATE -sALLOW_MEMORY_GROWTH=1 -sENVIRONMENT=node -sEXIT_RUNTIME=1)
