// JSON pieces shared by the CLI's reports.
#pragma once

#include <nlohmann/json.hpp>
#include <vector>

#include "rmorph/align/align.hpp"
#include "rmorph/align/similarity.hpp"

namespace rmorph::cli {

/// {"scale", "rotation" (row-major 3×3), "translation"} of x' = scale·R·x + t.
inline nlohmann::json similarity_json(const align::Similarity& p) {
  std::vector<double> r, t;
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < 3; ++k) r.push_back(p.rotation(i, k));
  for (int i = 0; i < 3; ++i) t.push_back(p.translation[i]);
  return {{"scale", p.scale}, {"rotation", r}, {"translation", t}};
}

/// The initial alignment for a report: the similarity scan → model, its trimmed RMS (model units), the
/// fraction of scan samples near the model, the truncated chamfer distance model → scan ("uncovered"),
/// the winning start, the unit guess and where the scale came from (and how many scale hypotheses were
/// searched), and every start's screening RMS.
inline nlohmann::json alignment_json(const align::AlignReport& a) {
  nlohmann::json starts = nlohmann::json::array();
  for (std::size_t k = 0; k < a.start_names.size() && k < a.start_rms.size(); ++k) {
    starts.push_back({{"name", a.start_names[k]}, {"rms", a.start_rms[k]}});
  }
  return {{"scan_to_model", similarity_json(a.transform)}, {"rms", a.rms}, {"overlap", a.overlap},
          {"uncovered", a.uncovered},
          {"start", a.start >= 0 ? a.start_names[static_cast<std::size_t>(a.start)] : ""},
          {"scan_unit", a.scan_unit.unit}, {"scan_size", a.scan_unit.size}, {"scale_source", a.scale_source},
          {"start_scale", a.start_scale}, {"scale_from_size", a.scale_from_size}, {"hypotheses", a.hypotheses},
          {"starts", starts}};
}

}  // namespace rmorph::cli
