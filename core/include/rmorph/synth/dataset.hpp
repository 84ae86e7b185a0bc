// A ground-truth data set on disk (`rmorph synth`): per scan i (stem "scan_0007"):
//   scan_0007.ply         the scan: binary PLY, float x y z in the scan unit, uchar sRGB colours, triangles
//   scan_0007.truth.bin   per scan vertex its reference triangle + barycentrics (see synth::truth_binary)
//   scan_0007.truth.json  true coefficients, the similarity (4×4, face metres → scan unit), counts,
//                         missing fraction, noise, the file names
//   scan_0007.face.ply    the complete true face in reference topology (face frame, metres, no noise)
//   scan_0007.example.ply with `registered`: a registered example of another face of the class, as a
//                         correspondence step gives it (make_registered_example: reference topology, the
//                         scan unit, noise, holes marked by the `uchar valid` property) — input for
//                         `rmorph build`
// and once: reference.ply (the mean face, whose triangles the truth indexes) and dataset.json (the manifest:
// generator, options, class variances, the list of scans). Every file is written atomically.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "rmorph/common/progress.hpp"
#include "rmorph/common/status.hpp"
#include "rmorph/io/obj.hpp"
#include "rmorph/synth/face_class.hpp"
#include "rmorph/synth/scan.hpp"

namespace rmorph::synth {

struct DatasetOptions {
  int count = 10;                     ///< scans (default 10), 1..100000
  std::uint64_t seed = 1;             ///< scan i uses scan_seed(seed, i)
  std::string source = "procedural";  ///< "procedural" or "ict"
  std::string ict_path;               ///< ict_face_identity.bin, used when source is "ict"
  std::string unit = "mm";            ///< scan unit: "mm", "cm" or "m" (sets scan.unit_factor)
  ScanOptions scan;                   ///< per-scan options (unit_factor is overwritten from `unit`)
  /// Also write scan_NNNN.example.ply (see above), with the scan's missing fraction, noise and colour
  /// noise (default false).
  bool registered = false;
};

/// Scan units per metre for "mm", "cm", "m"; kInvalidArgument otherwise.
StatusOr<double> unit_factor(const std::string& unit);

/// The face class of `source`. Errors: kInvalidArgument for an unknown source; for "ict" the errors of
/// io::read_file (kNotFound naming the path) and of ict_face_class.
StatusOr<FaceClass> load_face_class(const std::string& source, const std::string& ict_path);

/// The bytes of one scan's four files (names: stem + ".ply", ".truth.bin", ".truth.json", ".face.ply")
/// and, for a textured scan (ScanOptions::texture_size), the textured OBJ + MTL + PNG (stem + ".obj",
/// ".mtl", "_0.png"; io::textured_obj_files) and the grey variant without any colour (stem + ".grey.ply":
/// the same geometry, as a geometry-only scanner delivers it).
struct ScanFiles {
  std::string stem;
  std::vector<std::uint8_t> ply, truth_bin, face_ply;
  std::string truth_json;
  std::vector<io::NamedFile> textured;
  std::vector<std::uint8_t> grey_ply;
};
StatusOr<ScanFiles> encode_scan(const Scan& scan, int index, const std::string& unit);

/// Generates and writes the data set into the existing folder `dir`. Reports phase "synth" per scan;
/// returns kCancelled when `cancel` is set between scans (files written so far stay, dataset.json is not
/// written). Errors: bad options (kInvalidArgument), the face class's, kIoError from writing.
Status write_dataset(const std::string& dir, const DatasetOptions& options, ProgressSink* progress = nullptr,
                     const CancelToken* cancel = nullptr);

}  // namespace rmorph::synth
