// The rmorph model file (DESIGN.md §5) and GLB export of a mesh.
//
// A model is one binary glTF 2.0 (.glb) that any viewer opens:
//  - one buffer (the GLB binary chunk), one bufferView per accessor (4-byte aligned, targets set), one
//    scene with one node referencing one mesh; asset.generator "rmorph";
//  - one mesh, one triangle primitive; base attributes POSITION (s̄, metres, with min/max) and COLOR_0
//    (t̄, linear RGB, float VEC3) when textured; indices uint32; no NORMAL (viewers compute normals);
//  - morph targets: first the k_s shape components (POSITION deltas = columns of C_s, metres, with
//    min/max), then the k_t texture components (COLOR_0 deltas = columns of C_t). So the morph weights
//    are α then β, each ~N(0, 1); `mesh.weights` is k_s + k_t zeros (absent when there is no target) and
//    `mesh.extras.targetNames` names them ("shape_0", …, "texture_0", …);
//  - compact targets (GlbWriteOptions::targets, the default): the shape and expression targets'
//    POSITION as normalized SHORT VEC3 (KHR_mesh_quantization, byteStride 8) with a per-target scale
//    `target_scale` in their header part (so a glTF viewer's morph weight for α_j is α_j · s_j), and
//    natively every target's bufferView compressed with EXT_meshopt_compression (mode ATTRIBUTES; the
//    reader decodes it itself, natively and in wasm). Both extensions are then required;
//  - version 2, a model with an expression part (model::MorphableModel::expression): after the shape
//    targets its k_e components (POSITION deltas = columns of C_e, "expression_0", …) and then its mean ē
//    ("expression_mean", weight 0: the base POSITION s̄ already includes ē); so the weights are α, γ, 0,
//    β. A model without one is written as version 1;
//  - when textured, every target carries both attributes: a shape target's COLOR_0 and a texture
//    target's POSITION are one shared accessor without bufferView, which glTF 2.0 §3.6.2 defines as all
//    zeros (it costs no bytes). glTF and gltf-validator accept targets with different attribute sets,
//    but three.js's GLTFLoader (r187) substitutes the *base* attribute for a missing one while treating
//    targets as relative, so β would also scale the positions and α add the mean colour;
//  - statistics in `asset.extras.rmorph` (and nowhere else), a JSON object:
//      { "format": "rmorph-model", "version": 1,
//        "unit": "m" | "cm" | "mm",        // the unit the model was learnt in; the file is in metres
//        "vertices": n, "triangles": f, "examples": m, "generator": "...",
//        "shape":   { "components": k_s, "sigma2": σ²_s, "w": [w_i …] },   // σ² and wᵢ in the model's unit
//        "texture": { "components": k_t, "sigma2": σ²_t, "w": [w_i …] },  // k_t = 0, σ² 0, w [] untextured
//        "expression": { "components": k_e, "sigma2": σ²_e, "w": [w_i …] },  // version 2, optional
//        (each part may carry "target_scale": [s_j …], one per target incl. expression_mean: quantized)
//        "landmarks": [ { "name": "...", "point": [x, y, z] } … ] }            // optional, model unit
//    Positions and the shape basis are multiplied by meters_per_unit(unit) on writing and divided on
//    reading (bit-exact for "m"); σ² and wᵢ are stored unconverted (doubles, shortest round-trip form).
//    A reader refuses a glTF without it ("not an rmorph model") and a version newer than it knows.
// Readers accept GLB and glTF JSON (buffers embedded as data URIs; no external files), float or
// normalised-integer attributes, sparse and bufferView-less accessors, and natively Draco-compressed
// base attributes (KHR_draco_mesh_compression, which the Emscripten build refuses as kUnsupported).
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "rmorph/common/status.hpp"
#include "rmorph/mesh/mesh.hpp"
#include "rmorph/model/morphable_model.hpp"

namespace rmorph::io {

/// The newest model file version this build reads and the one it writes.
inline constexpr int kModelFileVersion = 2;

/// How a GLB is written. Defaults: plain accessors, no compression.
/// How a model's morph targets are stored (GlbWriteOptions::targets).
enum class TargetStorage {
  kFloat32,       ///< plain FLOAT VEC3 accessors (12 bytes per vertex and target)
  kInt16,         ///< shape and expression targets as normalized SHORT (KHR_mesh_quantization), 8 bytes
  kInt16Meshopt,  ///< kInt16, and every target's bufferView compressed (EXT_meshopt_compression)
  kCompact,       ///< kInt16Meshopt where this build encodes meshopt (native), else kInt16 (default)
};

struct GlbWriteOptions {
  /// Morph target storage (default kCompact). Quantized: target j holds the integers round(c_ij / δ_j),
  /// stored as normalized SHORT with `target_scale` s_j = 32767 δ_j in the header, so a reader takes
  /// c_j = s_j · decoded. The step δ_j = min(max(quantization_step, m_j / 32767), m_j / (2^b − 1)) with
  /// m_j = max_i |c_ij| and b = quantization_min_bits: an absolute step where it leaves the column b bits
  /// or more, else b bits of its range (small components keep their direction, so the basis' span
  /// survives: principal angles ≈ 2^-b). A coordinate of an instance moves by at most Σ_j |α_j| δ_j / 2.
  /// Texture targets (COLOR_0 deltas) likewise, with color_quantization_step.
  TargetStorage targets = TargetStorage::kCompact;
  /// δ of the quantized targets, metres (default 2.5e-7: a quarter micrometre, so that an instance
  /// with α ~ N(0, I) over 199 components moves well under the 10 µm a face model may lose — the
  /// README's table, from tools/bench/bench_model_file.cpp; coarser steps leave fewer significant bits
  /// for meshopt to code).
  double quantization_step = 2.5e-7;
  int quantization_min_bits = 13;  ///< b above, 8..15 (default 13)
  /// δ of quantized texture targets (linear RGB in [0, 1]; default 2^-14 ≈ 6e-5, a sixtieth of an 8-bit
  /// sRGB step at mid-grey).
  double color_quantization_step = 1.0 / 16384.0;
  /// Compress the base attributes and indices with KHR_draco_mesh_compression (natively only: the
  /// Emscripten build returns kUnsupported). Morph targets stay plain accessors (the extension covers
  /// none) and a model is always sequentially encoded so its vertex order, which the targets index, is
  /// kept; a mesh uses Edgebreaker unless `draco_keep_order` (and falls back to sequential encoding when
  /// Edgebreaker would drop or split vertices). Decoded values are within quantization of the input:
  /// per axis at most (bounding box extent) / (2^bits − 1) / 2 for positions, 1 / (2^bits − 1) / 2
  /// for colours.
  bool draco = false;
  bool draco_keep_order = false;
  int position_bits = 14;  ///< Draco quantization of POSITION, 1..30 (default 14: 12 µm on a 0.2 m head)
  int normal_bits = 10;    ///< of NORMAL
  int color_bits = 10;     ///< of COLOR_0 (8-bit sRGB needs about 10 in linear space)
  int compression_level = 7;  ///< 0 (fastest) .. 10 (smallest), Draco's speed options as 10 − level
};

/// Metres per unit for "m", "cm", "mm"; 0 for anything else.
double meters_per_unit(const std::string& unit);

/// Serialises a model to GLB bytes. Errors: kInvalidArgument when `model.check()` fails or the unit is
/// unknown; kUnsupported for `options.draco` under Emscripten.
StatusOr<std::vector<std::uint8_t>> model_to_glb(const model::MorphableModel& model,
                                                 const GlbWriteOptions& options = {});
/// Parses a model from GLB bytes; `name` is used in messages. Errors: kInvalidData for a file that is not
/// GLB or not valid glTF, "not an rmorph model" when `asset.extras.rmorph` is absent, sizes that
/// disagree; kUnsupported for a newer version.
/// Every message starts with "NAME: ", e.g. "NAME: empty file", "NAME: truncated GLB: …",
/// "NAME: model file version 7 is newer than this rmorph reads (1)". Also kInvalidData for missing or
/// negative statistics, non-finite values, indices out of range and a model failing `check()`;
/// kUnsupported for required glTF extensions it lacks (Draco under Emscripten). Never throws.
StatusOr<model::MorphableModel> model_from_glb(std::span<const std::uint8_t> bytes, const std::string& name);

/// The model file version a model GLB declares (asset.extras.rmorph.version, 1..kModelFileVersion),
/// from its JSON alone; the errors of model_from_glb's header checks.
StatusOr<int> model_file_version(std::span<const std::uint8_t> bytes, const std::string& name);

Status write_model(const std::string& path, const model::MorphableModel& model,
                   const GlbWriteOptions& options = {});  ///< atomic
StatusOr<model::MorphableModel> read_model(const std::string& path);

/// A mesh as a plain GLB (POSITION, NORMAL, COLOR_0 when coloured, uint32 indices); positions are scaled
/// by `meters_per_unit` so the file is in metres. Missing vertices are kept (the topology is unchanged)
/// but triangles touching them are dropped. The mesh must pass `mesh::validate`.
/// Details glTF forces: a vertex whose normal is zero gets (0, 0, 1) (normals must be unit length); a
/// missing vertex with a non-finite position takes the first observed vertex's (accessors must be
/// finite); colours are clamped to [0, 1]; with no triangle left the primitive is a point list.
/// Errors: mesh::validate's (kInvalidData), kInvalidArgument for meters_per_unit not finite and > 0.
/// With `options.draco` the triangles are Draco-compressed (a point list is written plain). A textured
/// mesh (without draco) is written with its texture: one primitive per image with TEXCOORD_0 and a
/// material whose base colour texture is the image as an embedded PNG (times its factor), one vertex per
/// distinct (vertex, texture coordinate) in vertex order (a mesh whose vertices have one coordinate each
/// keeps its vertices, less those no drawn triangle uses), no COLOR_0 on them; untextured triangles in a
/// primitive of their own with COLOR_0. With draco the texture is dropped (vertex colours only).
StatusOr<std::vector<std::uint8_t>> mesh_to_glb(const mesh::Mesh& mesh, double meters_per_unit = 1.0,
                                                const GlbWriteOptions& options = {});
Status write_mesh_glb(const std::string& path, const mesh::Mesh& mesh, double meters_per_unit = 1.0,
                      const GlbWriteOptions& options = {});  ///< atomic

}  // namespace rmorph::io
