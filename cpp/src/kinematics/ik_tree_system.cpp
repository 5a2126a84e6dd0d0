#include "primctl/kinematics/ik_tree_system.hpp"

#include <algorithm>
#include <cmath>

#include "primctl/common/error.hpp"

namespace primctl::kinematics {

TreeSystem::TreeSystem(const std::vector<int>& parents) {
    const Index n = static_cast<Index>(parents.size());
    for (Index v = 0; v < n; ++v) {
        const int parent = parents[static_cast<size_t>(v)];
        require(parent >= -1 && parent < v, "tree system: unknown ", v, " has parent ", parent, " (must be -1 .. ",
                v - 1, ")");
        std::vector<int> path;
        for (int a = parent; a >= 0; a = parents[static_cast<size_t>(a)]) path.push_back(a);
        std::reverse(path.begin(), path.end());
        depth_.push_back(static_cast<int>(path.size()));
        row_start_.push_back(static_cast<Index>(ancestors_.size()));
        ancestors_.insert(ancestors_.end(), path.begin(), path.end());
        ancestors_.push_back(static_cast<int>(v));
    }
    factor_ = Vector::Zero(stored());
    held_columns_ = Matrix::Zero(n, n);
    held_system_ = Matrix::Zero(n, n);
    held_multipliers_ = Vector::Zero(n);
    scratch_ = Vector::Zero(n);
}

std::vector<int> TreeSystem::path(Index v) const {
    return std::vector<int>(ancestors_.begin() + row_start(v), ancestors_.begin() + diagonal(v) + 1);
}

void TreeSystem::factorize(const Vector& matrix) {
    require(matrix.size() == stored(), "tree system: a matrix of ", matrix.size(), " entries, expected ", stored());
    factor_ = matrix;
    held_known_ = 0;
    double* L = factor_.data();
    for (Index k = size() - 1; k >= 0; --k) {
        const Index depth = depth_[static_cast<size_t>(k)];
        double* row = L + row_start(k);
        if (!(row[depth] > 0)) {
            std::fill(row, row + depth, 0.0);
            row[depth] = 1.0;
            continue;
        }
        row[depth] = std::sqrt(row[depth]);
        const double inverse = 1.0 / row[depth];
        for (Index p = 0; p < depth; ++p) row[p] *= inverse;
        // The ancestor at place p of k's row has k's first p ancestors as its own: its row's update in one go.
        for (Index p = 0; p < depth; ++p) {
            double* ancestor = L + row_start(ancestors_[static_cast<size_t>(row_start(k) + p)]);
            const double f = row[p];
            for (Index q = 0; q <= p; ++q) ancestor[q] -= f * row[q];
        }
    }
}

void TreeSystem::substitute(Vector& x) const {
    // L^T y = x from the leaves up, then L x = y from the root down.
    for (Index k = size() - 1; k >= 0; --k) up_step(k, x);
    down(x);
}

void TreeSystem::up_step(Index k, Vector& x) const {
    const double* L = factor_.data();
    const Index start = row_start(k), depth = depth_[static_cast<size_t>(k)];
    x[k] /= L[start + depth];
    for (Index p = 0; p < depth; ++p) x[ancestors_[static_cast<size_t>(start + p)]] -= L[start + p] * x[k];
}

void TreeSystem::down(Vector& x) const {
    const double* L = factor_.data();
    for (Index k = 0; k < size(); ++k) {
        const Index start = row_start(k), depth = depth_[static_cast<size_t>(k)];
        double sum = x[k];
        for (Index p = 0; p < depth; ++p) sum -= L[start + p] * x[ancestors_[static_cast<size_t>(start + p)]];
        x[k] = sum / L[start + depth];
    }
}

void TreeSystem::hold(const std::vector<int>& held, const Vector& free, Vector& x) {
    // x_h = 0 for the held h: x = free - U mu, U = matrix^-1 E (E: the held unit columns), (E^T U) mu = E^T free.
    // The free unknowns' equations stay as they were; the held ones' are replaced by x_h = 0.
    const Index h = static_cast<Index>(held.size());
    for (Index a = held_known_; a < h; ++a) {
        // L^T y = e_v is zero off v's path to the root: the leaves-up half visits that path only.
        const int v = held[static_cast<size_t>(a)];
        scratch_.setZero();
        scratch_[v] = 1.0;
        for (Index p = depth(v); p >= 0; --p) up_step(column(v, static_cast<int>(p)), scratch_);
        down(scratch_);
        held_columns_.col(a) = scratch_;
    }
    held_known_ = h;
    // Cholesky of E^T U (a principal block of matrix^-1, positive definite) in place, lower triangle.
    auto S = held_system_.topLeftCorner(h, h);
    for (Index a = 0; a < h; ++a)
        for (Index b = 0; b <= a; ++b) S(a, b) = held_columns_(held[static_cast<size_t>(b)], a);
    for (Index a = 0; a < h; ++a) {
        for (Index b = 0; b < a; ++b) {
            double sum = S(a, b);
            for (Index q = 0; q < b; ++q) sum -= S(a, q) * S(b, q);
            S(a, b) = sum / S(b, b);
        }
        double pivot = S(a, a);
        for (Index q = 0; q < a; ++q) pivot -= S(a, q) * S(a, q);
        S(a, a) = std::sqrt(std::max(pivot, 1e-300));
    }
    auto mu = held_multipliers_.head(h);
    for (Index a = 0; a < h; ++a) {
        double sum = free[held[static_cast<size_t>(a)]];
        for (Index q = 0; q < a; ++q) sum -= S(a, q) * mu[q];
        mu[a] = sum / S(a, a);
    }
    for (Index a = h - 1; a >= 0; --a) {
        double sum = mu[a];
        for (Index q = a + 1; q < h; ++q) sum -= S(q, a) * mu[q];
        mu[a] = sum / S(a, a);
    }
    x = free;
    x.noalias() -= held_columns_.leftCols(h) * mu;
    for (int v : held) x[v] = 0.0;
}

}  // namespace primctl::kinematics
