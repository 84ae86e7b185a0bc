// Subset selection without a human (the paper's sec. 4, step 7): the supervisor judged caricatures
// (α·2) and anti-faces (α·−1) of each warped example for correspondence artefacts; rmorph measures them.
//
// For a warped example x (reference topology, `valid` marking found vertices) and the current mean m,
// the caricature at factor f is c = m + f·(x − m) on the found vertices — in model terms instance(f·α)
// for the example's own coefficients, computed vertex by vertex so that no model fit smooths the artefact
// away. The displacement x − m is first low-passed over the found vertices (umbrella steps, as many as
// (smooth_mm / mean edge length)², default 2 mm): a scanner's noise jitters each warped vertex by a
// fraction of a millimetre, which at 1 mm edges would fold the caricature everywhere, while
// correspondence artefacts are larger than that. On the triangles with three found vertices and their
// edges, relative to the mean:
//   - flipped: fraction of triangles whose normal turned more than 90° from the mean's;
//   - edges:   RMS of log(edge length in c / in the mean) — stretching and compression;
//   - rough:   RMS of the umbrella Laplacian of the displacement c − m over the found vertices, divided by
//              the mean's local edge length (noise and fold-overs);
//   - spikes:  fraction of found vertices where that Laplacian exceeds `spike_edges` local edge lengths;
//   - found:   fraction of the reference vertices found (too little found cannot be judged).
// Each is divided by its limit; the score is the largest ratio over the two factors, and an example is
// acceptable when score ≤ threshold. Criteria over their limits give the reason ("caricature: 3.1 %
// flipped triangles (limit 1 %)").
#pragma once

#include <string>

#include "rmorph/common/status.hpp"
#include "rmorph/mesh/mesh.hpp"

namespace rmorph::learn {

struct SelectionOptions {
  double threshold = 1.0;        ///< accept when score ≤ threshold (default 1); scales every limit below
  double max_flipped = 0.005;    ///< fraction of triangles flipped (default 0.5 %)
  double max_edge_rms = 0.25;    ///< RMS log edge-length ratio (default 0.25, about ±28 %)
  double max_rough_rms = 0.35;   ///< RMS Laplacian / local edge length (default 0.35)
  double spike_edges = 1.0;      ///< a spike: Laplacian above this many local edge lengths (default 1)
  double max_spikes = 0.005;     ///< fraction of vertices that are spikes (default 0.5 %)
  double min_found = 0.3;        ///< fewest found vertices, fraction (default 30 %)
  /// Scale below which displacements count as noise, millimetres (default 2; 0: no smoothing).
  double smooth_mm = 2.0;
};

/// The measures of one factor (caricature or anti-face).
struct ArtefactMeasures {
  double flipped = 0.0;
  double edge_rms = 0.0;
  double rough_rms = 0.0;
  double spikes = 0.0;
};

struct SelectionScore {
  ArtefactMeasures caricature;  ///< factor 2
  ArtefactMeasures antiface;    ///< factor −1
  double found = 0.0;
  double score = 0.0;           ///< max over criteria of measure / limit (found: limit / found)
  std::string reasons;          ///< criteria over threshold·limit, "; "-separated; empty when acceptable
  [[nodiscard]] bool acceptable(const SelectionOptions& options) const { return score <= options.threshold; }
};

/// The measures of the caricature c = mean + factor·(warped − mean). `warped` and `mean` share n vertices
/// and the triangles of `mean` are used; a spike is a Laplacian above `spike_edges` local edge lengths;
/// the displacement is low-passed by `smooth_iterations` umbrella steps (x ← x/2 + mean of neighbours/2)
/// first. Errors: kInvalidArgument for a vertex count mismatch.
StatusOr<ArtefactMeasures> measure_caricature(const mesh::Mesh& warped, const mesh::Mesh& mean, double factor,
                                              double spike_edges = 1.0, int smooth_iterations = 0);

/// Umbrella steps for a smoothing scale of `smooth_mm` on `mean`: round((smooth_mm·units_per_mm / h)²), h the
/// mean edge length, at most 50; 0 when smooth_mm is 0.
int smoothing_iterations(const mesh::Mesh& mean, double smooth_mm, double units_per_mm);

/// Scores `warped` against `mean` at factors 2 and −1 (see the file comment); `units_per_mm`: the meshes'
/// unit (1 for millimetres, 0.001 for metres). Errors as measure_caricature.
StatusOr<SelectionScore> score_example(const mesh::Mesh& warped, const mesh::Mesh& mean,
                                       const SelectionOptions& options = {}, double units_per_mm = 1.0);

}  // namespace rmorph::learn
