#include "primctl/segmentation/window_distances.hpp"

#include <algorithm>
#include <cmath>

#include "primctl/common/error.hpp"

namespace primctl::segmentation {

WindowDistances::WindowDistances(const WindowDistancesSettings& settings) : settings_(settings) {
    require(settings.dimension >= 1, "dimension must be >= 1, got ", settings.dimension);
    require(settings.window_length >= 2, "window_length must be >= 2, got ", settings.window_length);
    require(settings.kept_windows >= 1, "kept_windows must be >= 1, got ", settings.kept_windows);
    capacity_ = settings.kept_windows + settings.window_length;
    points_ = Matrix::Zero(settings.dimension, capacity_);
    kernel_row_ = Vector::Zero(capacity_);
    // A row's running sums span fewer than 2B columns; a power-of-two width turns the column ring into a mask.
    row_width_ = 1;
    while (row_width_ < 2 * capacity_) row_width_ *= 2;
    column_mask_ = row_width_ - 1;
    row_prefix_.assign(static_cast<size_t>(capacity_) * row_width_, 0.0);
    diagonal_sums_.assign(settings.kept_windows, 0.0);
    self_sums_.assign(settings.kept_windows, 0.0);
    set_kernel_width(settings.kernel_width);
}

void WindowDistances::set_kernel_width(double kernel_width) {
    require(points_seen_ == 0, "kernel_width can only change before the first point");
    require(std::isfinite(kernel_width) && kernel_width > 0, "kernel_width must be a positive number, got ",
            kernel_width);
    settings_.kernel_width = kernel_width;
    inverse_four_sigma_sq_ = 1.0 / (4.0 * kernel_width * kernel_width);
}

int WindowDistances::available() const {
    return static_cast<int>(std::min<Index>(settings_.kept_windows, windows_seen()));
}

double WindowDistances::log_density_scale() const {
    const double sigma = settings_.kernel_width;
    return -0.5 * settings_.dimension * std::log(4.0 * M_PI * sigma * sigma);
}

double WindowDistances::row_prefix(Index row, Index column) const {
    // Columns before the row's first kept column (or before the stream) contribute nothing.
    if (column < 0 || column <= row - capacity_) return 0.0;
    return row_prefix_[static_cast<size_t>((row % capacity_) * row_width_ + (column & column_mask_))];
}

double WindowDistances::row_range_sum(Index row, Index first, Index last) const {
    if (last < first) return 0.0;
    return row_prefix(row, last) - row_prefix(row, first - 1);
}

double WindowDistances::direct_block_sum(Index window_a, Index window_b) const {
    const Index W = settings_.window_length;
    double sum = 0.0;
    for (Index i = window_a - W + 1; i <= window_a; ++i) sum += row_range_sum(i, window_b - W + 1, window_b);
    return sum;
}

void WindowDistances::push(const double* point) {
    const Index t = points_seen_;
    const Index B = capacity_;
    const int slot = static_cast<int>(t % B);
    points_.col(slot) = Eigen::Map<const Vector>(point, settings_.dimension);

    // Kernel row of the new point against every point in the ring (stale columns are never read).
    kernel_row_ = ((points_.colwise() - points_.col(slot)).colwise().squaredNorm().transpose().array() *
                   -inverse_four_sigma_sq_).exp().matrix();

    // Row t: cumulative sums over its kept columns max(0, t-B+1) .. t.
    const Index first_column = std::max<Index>(0, t - B + 1);
    double running = 0.0;
    double* own_row = row_prefix_.data() + static_cast<size_t>(slot) * row_width_;
    for (Index j = first_column; j <= t; ++j) {
        running += kernel_row_[j % B];
        own_row[j & column_mask_] = running;
    }
    // Earlier rows grow by one column: K(i, t) = K(t, i).
    const Index column = t & column_mask_, previous_column = (t - 1) & column_mask_;
    for (Index i = first_column; i < t; ++i) {
        const Index row_slot = i % B;
        double* row = row_prefix_.data() + static_cast<size_t>(row_slot) * row_width_;
        row[column] = row[previous_column] + kernel_row_[row_slot];
    }
    points_seen_ = t + 1;

    const Index W = settings_.window_length;
    const Index first_window = W - 1;
    if (t < first_window) return;

    // Windows t and s = t - L each gain their newest point and lose their oldest one (see the header):
    // S(t, s) - S(t-1, s-1) = K(t, s-W+1..s) + K(s, t-W+1..t-1) - K(t-W, s-W..s-1) - K(s-W, t-W+1..t-1),
    // each term the difference of two entries of one row's running sums.
    const int lags = available();
    for (int L = 0; L < lags; ++L) {
        const Index s = t - L;
        if (s == first_window) {
            diagonal_sums_[L] = direct_block_sum(t, s);
            continue;
        }
        diagonal_sums_[L] += (row_prefix(t, s) - row_prefix(t, s - W)) +
                             (row_prefix(s, t - 1) - row_prefix(s, t - W)) -
                             (row_prefix(t - W, s - 1) - row_prefix(t - W, s - W - 1)) -
                             (row_prefix(s - W, t - 1) - row_prefix(s - W, t - W));
    }
    self_sums_[t % settings_.kept_windows] = diagonal_sums_[0];
}

void WindowDistances::distances(double* out) const {
    const Index t = newest_window();
    const double inverse_pairs = 1.0 / (double(settings_.window_length) * settings_.window_length);
    const int lags = available();
    for (int L = 0; L < lags; ++L) {
        const double self_s = self_sums_[(t - L) % settings_.kept_windows];
        out[L] = std::max(0.0, (diagonal_sums_[0] - 2.0 * diagonal_sums_[L] + self_s) * inverse_pairs);
    }
}

}  // namespace primctl::segmentation
