#pragma once
// Distances between kernel density estimates of sliding windows of embedded points (Kohlmorgen & Lemm 2001).
//
// Window t holds the embedded points y_{t-W+1} .. y_t; its density is a mixture of W Gaussian kernels of width
// sigma. The integrated squared difference of two such mixtures is closed-form:
//   d(p_a, p_b) = [S_aa - 2 S_ab + S_bb] / (W^2 (4 pi sigma^2)^(D/2)),
//   S_xy = sum_{i in a, j in b} exp(-|y_i - y_j|^2 / (4 sigma^2)).
// This class reports the dimensionless part [S_aa - 2 S_ab + S_bb] / W^2 (in [0, 2]); the factor
// (4 pi sigma^2)^(-D/2) only rescales every distance equally, so the segmenter folds it into its switching cost,
// which keeps the cost meaningful whatever the dimension and units of the data.
//
// Cost: every S_ab is a W x W block of the point-kernel matrix. Each kernel row keeps running (cumulative) sums
// over a ring buffer, and the block sums of all kept window pairs are carried along their diagonals:
// S(t, s) = S(t-1, s-1) + (edges entering) - (edges leaving), each edge a range of one kernel row. A new point
// costs O(buffer * D) for its kernel row plus O(1) per kept window; nothing is allocated after construction.
#include <vector>

#include "primctl/common/types.hpp"

namespace primctl::segmentation {

struct WindowDistancesSettings {
    int dimension = 1;       // D, length of one embedded point
    int window_length = 2;   // W, points per window
    int kept_windows = 1;    // N, the current window and the N-1 before it
    double kernel_width = 1; // sigma
};

class WindowDistances {
public:
    explicit WindowDistances(const WindowDistancesSettings& settings);

    // Sets sigma; only before the first point (the segmenter estimates it from its first points).
    void set_kernel_width(double kernel_width);

    // Adds the next embedded point (length D). Once W points have arrived, every call completes a new window.
    void push(const double* point);

    Index windows_seen() const {
        return points_seen_ < settings_.window_length ? 0 : points_seen_ - settings_.window_length + 1;
    }
    // Index (by its last point) of the newest window; valid when windows_seen() > 0.
    Index newest_window() const { return points_seen_ - 1; }
    // Number of kept windows with a distance to the newest one: min(N, windows_seen()).
    int available() const;

    // distances[L] = normalised distance between the newest window t and window t - L, L = 0 .. available()-1.
    void distances(double* out) const;
    // S(t, t - L), the raw block sum (for tests and diagnostics).
    double block_sum(int lag) const { return diagonal_sums_[lag]; }
    // (4 pi sigma^2)^(-D/2) as its natural logarithm: multiply a normalised distance by exp(this) to get the
    // paper's d(p_a, p_b).
    double log_density_scale() const;

    const WindowDistancesSettings& settings() const { return settings_; }

private:
    double row_range_sum(Index row, Index first, Index last) const;
    double row_prefix(Index row, Index column) const;
    double direct_block_sum(Index window_a, Index window_b) const;

    WindowDistancesSettings settings_;
    int capacity_;               // B = N + W points in the ring
    Index points_seen_ = 0;
    Matrix points_;              // D x B, column p % B is point p
    Vector kernel_row_;          // K(t, p) for the newest t, by ring column
    // row_prefix_[(i % B) * row_width_ + (j & column_mask_)] = sum of K(i, j') for j' from max(0, i-B+1) to j,
    // for |i - j| < B.
    Index row_width_ = 0;
    Index column_mask_ = 0;
    std::vector<double> row_prefix_;
    std::vector<double> diagonal_sums_;   // [L] = S(t, t-L) for the newest window t
    std::vector<double> self_sums_;       // [s % N] = S(s, s)
    double inverse_four_sigma_sq_ = 1;    // 1 / (4 sigma^2)
};

}  // namespace primctl::segmentation
