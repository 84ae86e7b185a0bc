// The Catch2 (v2) main of the rmorph suite, shared by the native and the wasm build.
#define CATCH_CONFIG_MAIN
#include <catch2/catch.hpp>
