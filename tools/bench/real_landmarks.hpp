// Landmarks of the real scans for the measurement programs: ICT-FaceKit's 68 Multi-PIE landmark vertices
// of the default model (landmarks.json) and a scan's own 68 points from menpo's .ljson beside it
// (../shared/data/scans/james), both in iBUG order (chin 0–16, brows 17–26, nose 27–35, eyes 36–47,
// mouth 48–67).
#pragma once

#include <cstdint>
#include <filesystem>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "rmorph/common/eigen.hpp"
#include "rmorph/common/status.hpp"
#include "rmorph/io/file.hpp"

namespace rmorph::bench {

inline StatusOr<nlohmann::json> read_json(const std::string& path) {
  RMORPH_ASSIGN_OR_RETURN(std::vector<std::uint8_t> bytes, io::read_file(path));
  nlohmann::json j = nlohmann::json::parse(bytes.begin(), bytes.end(), nullptr, false);
  if (j.is_discarded()) return invalid_data(path + ": not JSON");
  return j;
}

/// menpo's ljson grouping of the 68 iBUG points (james.ljson) → iBUG index, by the group order of the
/// file: chin 0–16, leye 36–41, reye 42–47, leyebrow 17–21, nose 27–35, reyebrow 22–26, mouth 48–67.
inline std::vector<int> menpo_to_ibug() {
  std::vector<int> map;
  const std::pair<int, int> groups[] = {{0, 17}, {36, 6}, {42, 6}, {17, 5}, {27, 9}, {22, 5}, {48, 20}};
  for (const auto& [first, count] : groups)
    for (int i = 0; i < count; ++i) map.push_back(first + i);
  return map;
}

/// The model's 68 landmark vertices (iBUG order) from ICT-FaceKit's landmarks.json; empty on error.
inline std::vector<int> model_landmark_vertices(const std::string& path) {
  auto j = read_json(path);
  if (!j.ok() || !j->contains("landmarks_68_multipie")) return {};
  return (*j)["landmarks_68_multipie"].get<std::vector<int>>();
}

/// The scan's 68 landmarks (scan frame and unit, iBUG order: column i is iBUG point i) from SCAN.ljson
/// beside `scan_path`, NaN where the file has none; 3×0 when there is no such file.
inline Eigen::Matrix3Xd scan_landmarks(const std::string& scan_path) {
  std::filesystem::path lj(scan_path);
  lj.replace_extension(".ljson");
  if (!std::filesystem::exists(lj)) return Eigen::Matrix3Xd(3, 0);
  auto j = read_json(lj.string());
  if (!j.ok()) return Eigen::Matrix3Xd(3, 0);
  const nlohmann::json pts = j->value("/groups/LJSON/landmarks/points"_json_pointer, nlohmann::json::array());
  const std::vector<int> ibug = menpo_to_ibug();
  Eigen::Matrix3Xd out = Eigen::Matrix3Xd::Constant(3, 68, std::numeric_limits<double>::quiet_NaN());
  for (std::size_t k = 0; k < pts.size() && k < ibug.size(); ++k) {
    if (!pts[k].is_array() || pts[k].size() < 3 || !pts[k][0].is_number()) continue;
    out.col(ibug[k]) = Eigen::Vector3d(pts[k][0].get<double>(), pts[k][1].get<double>(), pts[k][2].get<double>());
  }
  return out;
}

}  // namespace rmorph::bench
