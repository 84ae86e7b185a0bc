// Statismo / Basel Face Model HDF5 files (Lüthi et al., "Statismo – a framework for PCA based statistical
// models", Insight Journal 2012; the "MoMo" layout of scalismo-faces and the Basel Face Model 2017/2019).
//
// Layout read and written, per group G in `shape`, `color`, `expression` (colour and expression optional):
//   G/model/mean           3n floats (x y z or R G B interleaved per vertex)
//   G/model/pcaBasis       3n × k (HDF5 row-major): version 0.9 an orthonormal U, version 0.8 U·√λ
//   G/model/pcaVariance    k, the variances λᵢ
//   G/model/noiseVariance  the PPCA σ² of eq. 5 (shape () or (1,))
//   G/representer/points   3 × n, the reference mesh;  G/representer/cells  3 × t triangle indices
//   version/{majorVersion, minorVersion} (the file's; a group's own version is read when the root has none)
//   metadata/landmarks/json  [{"id": name, "coordinates": [x, y, z]}, …]  or
//   metadata/landmarks/text  one landmark per line: "name [visible] x y z"
//   metadata/rmorph/unit     rmorph's own: the length unit ("m", "cm", "mm") of a file it exported
//
// How it maps onto model::MorphableModel (eq. 5 and 10): C = U·√λ (0.9) or pcaBasis (0.8); since the
// file's U need not be exactly orthonormal (nor λ sorted), rmorph re-expresses the same Gaussian
// N(x̄, CCᵀ + σ²I) with orthogonal columns, C' = C·V from the eigen-decomposition CᵀC = VΛVᵀ, sorted by
// variance: the distribution, the span and the variances are the file's, only the coefficients' axes may
// rotate within components of equal variance. σ²_shape is the shape group's noiseVariance, σ²_texture the
// colour's. The expression group's mean is added to the shape mean (model::MorphableModel::expression).
// Statismo stores no unit: the model gets `StatismoOptions::unit` when given, else the unit rmorph's
// export wrote (metadata/rmorph/unit), else "mm" (the BFM's).
//
// The reading is split in two: an HDF5 part (native, libhdf5) that fills a StatismoContent, and
// model_from_statismo, which validates and converts it and needs no HDF5 (so the page can fill the same
// content from another HDF5 reader).
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "rmorph/common/status.hpp"
#include "rmorph/model/morphable_model.hpp"

namespace rmorph::io {

/// One numeric dataset: its dimensions (HDF5 order, row-major) and values converted to float.
struct StatismoArray {
  std::vector<std::uint64_t> dims;
  std::vector<float> values;
};

/// One statismo group (shape, color or expression) as stored.
struct StatismoGroup {
  StatismoArray mean;      ///< 3n
  StatismoArray basis;     ///< 3n × k
  StatismoArray variance;  ///< k
  double noise_variance = 0.0;
  StatismoArray points;    ///< 3 × n (may be empty: then n comes from the mean)
  std::vector<std::uint64_t> cell_dims;  ///< 3 × t
  std::vector<std::int64_t> cells;       ///< row-major, as stored
  int major_version = -1, minor_version = -1;  ///< the group's own version/, -1 when absent
};

struct StatismoContent {
  int major_version = -1, minor_version = -1;  ///< /version, -1 when absent
  std::optional<StatismoGroup> shape, color, expression;
  std::string landmarks_json, landmarks_text;  ///< metadata/landmarks, empty when absent
  std::string unit;  ///< metadata/rmorph/unit, empty when absent
};

struct StatismoOptions {
  /// The file's length unit ("m", "cm", "mm"); empty (default): the one rmorph's export wrote, else "mm"
  /// (statismo stores none; the Basel Face Model is in mm).
  std::string unit;
};

/// Validates and converts (see the file comment). Errors (kInvalidData) say what and where, e.g.
/// "shape/model/pcaBasis has 75 × 10 values, expected 75 × k", "shape/model/mean[12] is not finite",
/// "shape/representer/cells refers to vertex 31 of 25".
StatusOr<model::MorphableModel> model_from_statismo(const StatismoContent& content, const StatismoOptions& options = {});

// Native only (the rmorph_statismo library, libhdf5):

/// The file's content. `name` is used in messages. Errors: kInvalidData for a file that is not HDF5, a
/// missing or malformed dataset, sizes that would need far more memory than the file holds, and a file
/// that crashes libhdf5 (1.10 does on some corrupt files: the library reads in a forked child process,
/// whose death is this one message); kNotFound. Never throws; HDF5's own error stack is not printed.
StatusOr<StatismoContent> read_statismo_content(const std::string& path);
StatusOr<StatismoContent> statismo_content_from_bytes(std::span<const std::uint8_t> bytes, const std::string& name);

/// read_statismo_content + model_from_statismo; every message starts with "NAME: ".
StatusOr<model::MorphableModel> read_statismo(const std::string& path, const StatismoOptions& options = {});
StatusOr<model::MorphableModel> statismo_from_bytes(std::span<const std::uint8_t> bytes, const std::string& name,
                                                    const StatismoOptions& options = {});

/// Statismo 0.9 (shape; colour and expression when the model has them; σ² as noiseVariance; landmarks as
/// metadata/landmarks/json), written atomically. Lengths are written in the model's unit. Errors:
/// kInvalidArgument for a model failing check(); I/O errors.
Status write_statismo(const std::string& path, const model::MorphableModel& model);
StatusOr<std::vector<std::uint8_t>> statismo_to_bytes(const model::MorphableModel& model);

}  // namespace rmorph::io
