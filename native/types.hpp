// exodyn native backend: the Eigen types shared by every header, and the constants.

#pragma once

#include <Eigen/Core>

namespace exodyn {

using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;
using Vec4 = Eigen::Vector4d;
using Mat2 = Eigen::Matrix2d;
using Mat3 = Eigen::Matrix3d;
using VecX = Eigen::VectorXd;
using MatX = Eigen::MatrixXd;
using MatXR = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Vec10 = Eigen::Matrix<double, 10, 1>;
// The plant state (exodyn/plant.py): 10 entries, 14 with the servo-valve spool modelled
// (docs/design.md §7); fixed capacity, no heap allocation.
using State = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 14, 1>;

constexpr double kPi = 3.141592653589793;  // math.pi

}  // namespace exodyn
