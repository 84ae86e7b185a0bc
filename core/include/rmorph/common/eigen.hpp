// Eigen aliases used across rmorph. Stored geometry and bases are float32; accumulations and small
// solves are float64 (DESIGN.md §4). Column-major throughout; a 3×n matrix holds one point per column.
#pragma once

#include <Eigen/Core>
#include <cstdint>

namespace rmorph {

using Matrix3Xf = Eigen::Matrix<float, 3, Eigen::Dynamic>;     ///< 3×n points or colours, float32
using Matrix3Xi = Eigen::Matrix<std::int32_t, 3, Eigen::Dynamic>;  ///< 3×f triangle vertex indices
using Matrix2Xf = Eigen::Matrix<float, 2, Eigen::Dynamic>;     ///< 2×m texture coordinates, float32
using MatrixXf = Eigen::MatrixXf;
using MatrixXd = Eigen::MatrixXd;
using VectorXf = Eigen::VectorXf;
using VectorXd = Eigen::VectorXd;
using Vector3d = Eigen::Vector3d;
using Vector3f = Eigen::Vector3f;
/// Per-vertex flags (1 = observed / valid, 0 = missing); uint8 so it maps to a PLY `uchar valid`.
using MaskX = Eigen::Matrix<std::uint8_t, Eigen::Dynamic, 1>;

}  // namespace rmorph
