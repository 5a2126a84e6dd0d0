#pragma once
// Eigen types of the core, declared once. Row-major where data crosses to numpy (one frame per row).
#include <Eigen/Core>
#include <cstdint>

namespace primctl {

using Index = std::int64_t;
using Vector = Eigen::VectorXd;
using Matrix = Eigen::MatrixXd;
using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using VectorRef = Eigen::Ref<Vector>;
using ConstVectorRef = Eigen::Ref<const Vector>;

}  // namespace primctl
