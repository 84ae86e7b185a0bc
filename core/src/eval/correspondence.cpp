// Dense correspondence error against known ground truth: per-vertex Euclidean distance between the warped
// and the true position of each reference vertex the warp claims, summarised by mean, median, 95th
// percentile and maximum (the evaluation protocol of registration benchmarks, e.g. FAUST, Bogo et al.,
// CVPR 2014), with the claimed fraction reported beside it so that a method cannot score by claiming less.
#include "rmorph/eval/correspondence.hpp"

#include <string>
#include <vector>

#include "rmorph/eval/surface_distance.hpp"

namespace rmorph::eval {

StatusOr<CorrespondenceError> correspondence_error(const mesh::Mesh& warped, const Matrix3Xf& truth) {
  const Eigen::Index n = warped.num_vertices();
  if (truth.cols() != n) {
    return invalid_argument("correspondence error: the warped mesh has " + std::to_string(n) +
                            " vertices but the truth has " + std::to_string(truth.cols()));
  }
  if (warped.has_mask() && warped.valid.size() != n) {
    return invalid_argument("correspondence error: the valid mask does not match the vertex count");
  }
  std::vector<double> d;
  d.reserve(static_cast<std::size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i) {
    if (!warped.is_valid(i)) continue;
    if (!warped.positions.col(i).allFinite() || !truth.col(i).allFinite()) {
      return invalid_argument("correspondence error: vertex " + std::to_string(i) + " is claimed but not finite");
    }
    d.push_back((warped.positions.col(i) - truth.col(i)).cast<double>().norm());
  }
  const DistanceStats s = summarize(std::move(d));
  CorrespondenceError e;
  e.mean = s.mean;
  e.median = s.median;
  e.p95 = s.p95;
  e.max = s.max;
  e.claimed = s.count;
  e.total = n;
  e.claimed_fraction = n > 0 ? static_cast<double>(s.count) / static_cast<double>(n) : 0.0;
  return e;
}

}  // namespace rmorph::eval
