#pragma once
// Symmetric positive definite systems with the sparsity of a kinematic tree, as the marker IK's normal
// equations have: unknowns i > j are coupled only when j is an ancestor of i (a marker moves with the joints of
// its chain and the floating base, nothing else). An unknown's ancestors are a path, so its row of the lower
// triangle is stored densely as its depth() ancestors in increasing order, then its diagonal ("tree rows", all
// rows in one vector). Eliminating from the leaves up fills nothing in: factorize() costs the sum over the
// unknowns of their depth squared, not n^3 / 3, and every update is one contiguous row operation (Featherstone's
// LTL factorization of a branched tree's joint-space matrix, Proc. R. Soc. A 461, 2005). Nothing is allocated
// after construction.
#include <vector>

#include "primctl/common/types.hpp"

namespace primctl::kinematics {

class TreeSystem {
public:
    // parents[v] < v is unknown v's parent, -1 for a root. Throws primctl::Error otherwise.
    explicit TreeSystem(const std::vector<int>& parents);

    Index size() const { return static_cast<Index>(depth_.size()); }
    Index stored() const { return static_cast<Index>(ancestors_.size()); }  // length of a matrix in tree rows
    int depth(Index v) const { return depth_[static_cast<size_t>(v)]; }
    Index row_start(Index v) const { return row_start_[static_cast<size_t>(v)]; }
    // Column of entry p of v's row: its p-th ancestor from the root for p < depth(v), v itself for p = depth(v).
    int column(Index v, int p) const { return ancestors_[static_cast<size_t>(row_start_[static_cast<size_t>(v)] + p)]; }
    Index diagonal(Index v) const { return row_start(v) + depth(v); }
    // The path from the root to v (v's ancestors, then v): the columns of v's row, in increasing order.
    std::vector<int> path(Index v) const;

    // Factorizes `matrix` (tree rows) as L^T L. An unknown whose pivot is not positive (nothing pins it down) is
    // decoupled, its equation x_v = b_v: the IK's right-hand side is 0 there (no marker moves it).
    void factorize(const Vector& matrix);
    // x = matrix^-1 x with the last factorization.
    void substitute(Vector& x) const;
    // x = the solution with the unknowns `held` fixed at 0 (their rows and columns out of the system), from
    // `free` = matrix^-1 b: one substitution per held unknown (its column of matrix^-1) instead of a new
    // factorization. `held` may grow between calls after one factorize(); the columns of the earlier ones are
    // kept.
    void hold(const std::vector<int>& held, const Vector& free, Vector& x);

private:
    void up_step(Index k, Vector& x) const;  // unknown k's step of L^T y = x, from the leaves up
    void down(Vector& x) const;              // L x = y, from the root down

    std::vector<int> depth_;
    std::vector<Index> row_start_;
    std::vector<int> ancestors_;
    Vector factor_;             // L, tree rows
    Matrix held_columns_;       // size x size: the held unknowns' columns of matrix^-1
    Matrix held_system_;        // their rows of those columns, factorized in place
    Vector held_multipliers_;
    Vector scratch_;
    Index held_known_ = 0;      // held unknowns whose column is in held_columns_
};

}  // namespace primctl::kinematics
