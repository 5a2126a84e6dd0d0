#pragma once
// Slow reference: the window distance computed straight from its definition, O(W^2 D) per pair.
#include <cmath>

#include "primctl/common/types.hpp"

namespace primctl::reference {

// points: D x n, column i is embedded point i. Window w holds points w-W+1 .. w.
inline double block_sum(const Matrix& points, Index a, Index b, int W, double sigma) {
    double sum = 0.0;
    const double inv = 1.0 / (4.0 * sigma * sigma);
    for (Index i = a - W + 1; i <= a; ++i)
        for (Index j = b - W + 1; j <= b; ++j) sum += std::exp(-(points.col(i) - points.col(j)).squaredNorm() * inv);
    return sum;
}

// [S_aa - 2 S_ab + S_bb] / W^2
inline double normalised_distance(const Matrix& points, Index a, Index b, int W, double sigma) {
    return (block_sum(points, a, a, W, sigma) - 2.0 * block_sum(points, a, b, W, sigma) +
            block_sum(points, b, b, W, sigma)) / (double(W) * W);
}

}  // namespace primctl::reference
