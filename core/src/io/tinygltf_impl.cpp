// The one translation unit that compiles tinygltf's implementation, with rmorph's configuration
// (tinygltf_config.hpp). Only rmorph_io sees tinygltf: the core never includes it (DESIGN.md §3).
#define TINYGLTF_IMPLEMENTATION
#include "tinygltf_config.hpp"
