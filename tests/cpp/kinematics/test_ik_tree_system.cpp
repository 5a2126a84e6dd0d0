#include "primctl/kinematics/ik_tree_system.hpp"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <random>

#include "primctl/common/error.hpp"

using namespace primctl;
using namespace primctl::kinematics;

namespace {

// A random tree of n unknowns (the first six a chain, as the IK's floating base) and a positive definite matrix
// with its sparsity: sums of B^T B over random root paths, as markers make the normal equations.
struct RandomSystem {
    std::vector<int> parents;
    Matrix dense;
};

RandomSystem random_system(int n, unsigned seed) {
    std::mt19937 rng(seed);
    RandomSystem s;
    for (int v = 0; v < n; ++v) s.parents.push_back(v == 0 ? -1 : v < 6 ? v - 1 : std::uniform_int_distribution<int>(5, v - 1)(rng));
    const TreeSystem tree(s.parents);
    std::normal_distribution<double> normal(0.0, 1.0);
    s.dense = Matrix::Identity(n, n) * 1e-3;
    for (int marker = 0; marker < 3 * n; ++marker) {
        const std::vector<int> path = tree.path(std::uniform_int_distribution<int>(0, n - 1)(rng));
        Matrix block(3, static_cast<Index>(path.size()));
        for (Index i = 0; i < block.size(); ++i) block.data()[i] = normal(rng);
        const Matrix product = block.transpose() * block;
        for (size_t a = 0; a < path.size(); ++a)
            for (size_t b = 0; b < path.size(); ++b) s.dense(path[a], path[b]) += product(Index(a), Index(b));
    }
    return s;
}

Vector tree_rows(const TreeSystem& tree, const Matrix& dense) {
    Vector rows(tree.stored());
    for (Index v = 0; v < tree.size(); ++v)
        for (int p = 0; p <= tree.depth(v); ++p) rows[tree.row_start(v) + p] = dense(v, tree.column(v, p));
    return rows;
}

}  // namespace

TEST(TreeSystem, SolvesAsADenseFactorizationOnRandomTrees) {
    for (unsigned seed = 1; seed <= 5; ++seed) {
        const RandomSystem s = random_system(54, seed);
        TreeSystem tree(s.parents);
        // Entries off the tree's paths are exact zeros: the sparsity the factorization relies on.
        for (Index i = 0; i < 54; ++i)
            for (Index j = 0; j < i; ++j) {
                const std::vector<int> path = tree.path(i);
                if (std::find(path.begin(), path.end(), j) == path.end()) ASSERT_EQ(s.dense(i, j), 0.0);
            }
        tree.factorize(tree_rows(tree, s.dense));
        const Vector rhs = Vector::LinSpaced(54, -1.0, 2.0);
        Vector x = rhs;
        tree.substitute(x);
        const Vector reference = s.dense.ldlt().solve(rhs);
        EXPECT_LT((x - reference).norm(), 1e-9 * reference.norm()) << "seed " << seed;
    }
}

TEST(TreeSystem, HeldUnknownsSolveAsTheDenseSystemWithoutThem) {
    const RandomSystem s = random_system(40, 7);
    TreeSystem tree(s.parents);
    tree.factorize(tree_rows(tree, s.dense));
    const Vector rhs = Vector::LinSpaced(40, 1.0, -3.0);
    Vector free = rhs;
    tree.substitute(free);
    std::vector<int> held = {39, 12};
    Vector x;
    tree.hold(held, free, x);
    held.push_back(20);  // a second pass holds one more, as the IK's active set does
    tree.hold(held, free, x);
    Matrix reduced = s.dense;
    Vector reduced_rhs = rhs;
    for (int h : held) {
        reduced.row(h).setZero();
        reduced.col(h).setZero();
        reduced(h, h) = 1.0;
        reduced_rhs[h] = 0.0;
    }
    const Vector reference = reduced.ldlt().solve(reduced_rhs);
    EXPECT_LT((x - reference).norm(), 1e-9 * reference.norm());
    for (int h : held) EXPECT_EQ(x[h], 0.0);
}

TEST(TreeSystem, AnUnknownNothingPinsDownIsDecoupled) {
    const std::vector<int> parents = {-1, 0, 1, 1};
    TreeSystem tree(parents);
    Matrix dense = Matrix::Zero(4, 4);
    dense.topLeftCorner(3, 3) << 4, 1, 1, 1, 3, 0.5, 1, 0.5, 2;
    tree.factorize(tree_rows(tree, dense));  // unknown 3: a zero row and diagonal
    Vector x = Vector::Ones(4);
    x[3] = 0.5;
    tree.substitute(x);
    EXPECT_TRUE(x.allFinite());
    EXPECT_DOUBLE_EQ(x[3], 0.5);
    const Vector reference = dense.topLeftCorner(3, 3).ldlt().solve(Vector::Ones(3));
    EXPECT_LT((x.head(3) - reference).norm(), 1e-12);
}

TEST(TreeSystem, RefusesAParentThatDoesNotComeFirst) {
    try {
        TreeSystem tree({-1, 2, 0});
        FAIL();
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("unknown 1 has parent 2"), std::string::npos) << e.what();
    }
}
