// JSON pieces shared by the CLI's reports.
#pragma once

#include <nlohmann/json.hpp>
#include <vector>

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

}  // namespace rmorph::cli
