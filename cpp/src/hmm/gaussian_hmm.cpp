#include "primctl/hmm/gaussian_hmm.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <type_traits>

#include "primctl/common/error.hpp"

namespace primctl::hmm {

namespace {

constexpr double kNegativeInfinity = -std::numeric_limits<double>::infinity();
constexpr double kLogTwoPi = 1.8378770664093453;

void check_sequence(const GaussianHmm& model, const ConstSequence& sequence) {
    require(sequence.cols() == model.dimension(), "sequence has ", sequence.cols(), " values per frame, the model ",
            model.dimension());
    // x - x is 0 for a finite x and NaN otherwise: the sum is one vectorised pass, where allFinite() tests one
    // value at a time (and went down the columns of these row-major frames)
    if ((sequence.array() - sequence.array()).sum() == 0.0) return;
    for (Index t = 0; t < sequence.rows(); ++t)
        require(sequence.row(t).allFinite(), "sequence contains non-finite values (frame ", t, ")");
}

// A state's means and variances are re-estimated only from an occupancy (its posteriors summed over the data)
// above kOccupied. A posterior below kNegligiblePosterior then weighs less than 1e-80 of the state's statistics
// even over 10^7 frames, far below the rounding of a double (1e-16), so training leaves it out of them: such
// posteriors are mostly denormal numbers or their products are, each of which costs the processor about a
// hundred times a normal operation (without them training took 40 % longer on the benchmark's data).
constexpr double kOccupied = 1e-12;
constexpr double kNegligiblePosterior = 1e-100;

// Scaled quantities stay far from overflow; only states the forward pass cannot reach ever get near it, and
// their terms are multiplied by zero.
constexpr double kLargest = 1e300;
constexpr double kLargestExponent = 690.0;

// The two products of training, written for the shapes they have here: a few states, one frame or one state at a
// time, 2D from a few dozen to a few hundred values, where a general matrix-vector product spends more on its
// set-up than on its arithmetic. Several independent sums, so that the additions' latency does not bound them.
// The same code is compiled twice: for the processor the library is built for (SSE2 on x86-64) and, where the
// processor has them, for AVX2 and FMA, chosen once when first used.
using Pack2 = double __attribute__((vector_size(16)));
#if defined(__x86_64__) && defined(__GNUC__)
#define PRIMCTL_HMM_AVX2 1
using Pack4 = double __attribute__((vector_size(32)));
#endif

template <typename P>
constexpr Index kWidth = sizeof(P) / sizeof(double);

template <typename P>
__attribute__((always_inline)) inline P load(const double* p) {
    P v;
    std::memcpy(&v, p, sizeof v);
    return v;
}
template <typename P>
__attribute__((always_inline)) inline void store(double* p, const P& v) {
    std::memcpy(p, &v, sizeof v);
}
template <typename P>
__attribute__((always_inline)) inline double total(const P& v) {
    double s = v[0];
    for (Index i = 1; i < kWidth<P>; ++i) s += v[i];
    return s;
}

#ifdef PRIMCTL_HMM_AVX2
// (total(a), total(b), total(c), total(d)): the four transposed, then added lane by lane.
__attribute__((always_inline)) inline Pack4 totals(const Pack4& a, const Pack4& b, const Pack4& c, const Pack4& d) {
    using Lanes = long long __attribute__((vector_size(32)));
    const Pack4 ab_even = __builtin_shuffle(a, b, Lanes{0, 4, 2, 6});
    const Pack4 ab_odd = __builtin_shuffle(a, b, Lanes{1, 5, 3, 7});
    const Pack4 cd_even = __builtin_shuffle(c, d, Lanes{0, 4, 2, 6});
    const Pack4 cd_odd = __builtin_shuffle(c, d, Lanes{1, 5, 3, 7});
    const Pack4 lane_0 = __builtin_shuffle(ab_even, cd_even, Lanes{0, 1, 4, 5});
    const Pack4 lane_1 = __builtin_shuffle(ab_odd, cd_odd, Lanes{0, 1, 4, 5});
    const Pack4 lane_2 = __builtin_shuffle(ab_even, cd_even, Lanes{2, 3, 6, 7});
    const Pack4 lane_3 = __builtin_shuffle(ab_odd, cd_odd, Lanes{2, 3, 6, 7});
    return ((lane_0 + lane_1) + lane_2) + lane_3;
}
#endif

// out[r] = constant[r] + rows[r] . x for R rows (m values each, `stride` apart), U packs of each row at a time.
template <typename P, int R, int U>
__attribute__((always_inline)) inline void dot_rows_block(const double* rows, Index stride, Index m, const double* x,
                                                          const double* constant, double* out) {
    constexpr Index W = kWidth<P>;
    P sum[R][U];
    for (int r = 0; r < R; ++r)
        for (int u = 0; u < U; ++u) sum[r][u] = P{};
    Index j = 0;
    for (; j + U * W <= m; j += U * W)
        for (int u = 0; u < U; ++u) {
            const P v = load<P>(x + j + u * W);
            for (int r = 0; r < R; ++r) sum[r][u] += load<P>(rows + r * stride + j + u * W) * v;
        }
    for (; j + W <= m; j += W) {
        const P v = load<P>(x + j);
        for (int r = 0; r < R; ++r) sum[r][0] += load<P>(rows + r * stride + j) * v;
    }
    for (int r = 0; r < R; ++r)
        for (int u = 1; u < U; ++u) sum[r][0] += sum[r][u];
#ifdef PRIMCTL_HMM_AVX2
    if constexpr (std::is_same_v<P, Pack4> && R == 4) {
        if (j == m) {  // the four totals at once, each added in total()'s order
            store<P>(out, load<P>(constant) + totals(sum[0][0], sum[1][0], sum[2][0], sum[3][0]));
            return;
        }
    }
#endif
    for (int r = 0; r < R; ++r) {
        double s = total(sum[r][0]);
        for (Index i = j; i < m; ++i) s += rows[r * stride + i] * x[i];
        out[r] = constant[r] + s;
    }
}

// out[i] = constant[i] + rows[i] . x for the n rows (m values each, `stride` apart) from `rows`.
template <typename P>
__attribute__((always_inline)) inline void dot_rows(const double* rows, Index stride, int n, Index m, const double* x,
                                                    const double* constant, double* out) {
    int i = 0;
    for (; i + 4 <= n; i += 4) dot_rows_block<P, 4, 2>(rows + i * stride, stride, m, x, constant + i, out + i);
    if (i + 2 <= n) {
        dot_rows_block<P, 2, 4>(rows + i * stride, stride, m, x, constant + i, out + i);
        i += 2;
    }
    if (i < n) dot_rows_block<P, 1, 4>(rows + i * stride, stride, m, x, constant + i, out + i);
}

// out[0..m) += sum_t weights[t * weight_stride] rows[t * row_stride + 0..m), over `count` rows.
template <typename P>
__attribute__((always_inline)) inline void add_weighted_rows(const double* weights, Index weight_stride,
                                                             const double* rows, Index row_stride, Index count,
                                                             Index m, double* out) {
    constexpr Index W = kWidth<P>;
    constexpr int U = 8;
    Index j = 0;
    for (; j + U * W <= m; j += U * W) {
        P sum[U];
        for (int u = 0; u < U; ++u) sum[u] = load<P>(out + j + u * W);
        for (Index t = 0; t < count; ++t) {
            const double g = weights[t * weight_stride];
            const double* r = rows + t * row_stride + j;
            for (int u = 0; u < U; ++u) sum[u] += g * load<P>(r + u * W);
        }
        for (int u = 0; u < U; ++u) store<P>(out + j + u * W, sum[u]);
    }
    for (; j + W <= m; j += W) {
        P sum = load<P>(out + j);
        for (Index t = 0; t < count; ++t) sum += weights[t * weight_stride] * load<P>(rows + t * row_stride + j);
        store<P>(out + j, sum);
    }
    for (; j < m; ++j) {
        double sum = out[j];
        for (Index t = 0; t < count; ++t) sum += weights[t * weight_stride] * rows[t * row_stride + j];
        out[j] = sum;
    }
}

using DotRows = void (*)(const double*, Index, int, Index, const double*, const double*, double*);
using AddWeightedRows = void (*)(const double*, Index, const double*, Index, Index, Index, double*);
struct Kernels {
    DotRows dot_rows;
    AddWeightedRows add_weighted_rows;
};

void dot_rows_default(const double* rows, Index stride, int n, Index m, const double* x, const double* constant,
                      double* out) {
    dot_rows<Pack2>(rows, stride, n, m, x, constant, out);
}
void add_weighted_rows_default(const double* weights, Index weight_stride, const double* rows, Index row_stride,
                               Index count, Index m, double* out) {
    add_weighted_rows<Pack2>(weights, weight_stride, rows, row_stride, count, m, out);
}
#ifdef PRIMCTL_HMM_AVX2
__attribute__((target("avx2,fma"))) void dot_rows_avx2(const double* rows, Index stride, int n, Index m,
                                                         const double* x, const double* constant, double* out) {
    dot_rows<Pack4>(rows, stride, n, m, x, constant, out);
}
__attribute__((target("avx2,fma"))) void add_weighted_rows_avx2(const double* weights, Index weight_stride,
                                                                  const double* rows, Index row_stride, Index count,
                                                                  Index m, double* out) {
    add_weighted_rows<Pack4>(weights, weight_stride, rows, row_stride, count, m, out);
}
#endif

bool has_avx2() {
#ifdef PRIMCTL_HMM_AVX2
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#else
    return false;
#endif
}

const Kernels& kernels() {
    static const Kernels chosen = [] {
#ifdef PRIMCTL_HMM_AVX2
        if (has_avx2()) return Kernels{dot_rows_avx2, add_weighted_rows_avx2};
#endif
        return Kernels{dot_rows_default, add_weighted_rows_default};
    }();
    return chosen;
}

// One frame of the scaled forward recursion, over n states: from the predicted state probabilities
// P(s_t | o_0..o_t-1) and the frame's log emissions (in `emission`), alpha = P(s_t | o_0..o_t) and the scaled
// emissions e(k) = P(o_t | s_t = k) / P(o_t | o_0..o_t-1) the backward pass reuses (replacing the log emissions);
// returns log P(o_t | o_0..o_t-1). The emissions are shifted by the largest one among the states the frame can be
// in, so nothing underflows where it matters, whatever the dimension or the distance of the data from the model.
// Returns -inf, alpha untouched, when no state can produce the frame.
double forward_update(int n, const double* predicted, double* emission, double* alpha) {
    double shift = kNegativeInfinity;
    for (int k = 0; k < n; ++k)
        if (predicted[k] > 0) shift = std::max(shift, emission[k]);
    if (shift == kNegativeInfinity) return kNegativeInfinity;
    // std::exp, not Eigen's vectorised exp: it goes on to zero where Eigen's stops at e^-709.78 = 5.6e-309
    // (which gave a state whose emission is e^-40000 times the best one's a share of 5.6e-309 rather than none, as
    // much as a barely predicted state with the best emission), and is no slower for a frame's few states.
    for (int k = 0; k < n; ++k) emission[k] = std::exp(std::min(emission[k] - shift, kLargestExponent));
    double sum = 0.0;
    for (int k = 0; k < n; ++k) {
        alpha[k] = predicted[k] * emission[k];
        sum += alpha[k];
    }
    // Divided, not multiplied by 1 / sum: the sum can be as small as a denormal (the likeliest emission on a
    // barely predicted state), where its inverse overflows.
    for (int k = 0; k < n; ++k) {
        alpha[k] /= sum;
        emission[k] = std::min(emission[k] / sum, kLargest);
    }
    return shift + std::log(sum);
}

// P(s_t | o_0..o_t-1) from alpha(t-1), for the states `low`..`high` (the others are zero).
void forward_predict(const SparseTransitions& sparse, const double* previous, int low, int high, double* predicted) {
    for (int k = low; k <= high; ++k) {
        double sum = 0.0;
        for (const Transition& in : sparse.into(k)) sum += previous[in.state] * in.probability;
        predicted[k] = sum;
    }
}

// Scaled forward pass on a sequence's features (emission_features()): alpha(t) = P(s_t | o_0..o_t), the scaled
// emissions of forward_update(), and the states of each frame. Returns log P(O).
//
// A frame visits only the states it can be in (P(s_t | o_0..o_t-1) > 0), low(t)..high(t): those that alpha(t-1)
// leads to. For a left-to-right model the states already left behind (their alpha underflowed to an exact zero)
// and those not yet reachable cost nothing: their log emissions are never computed, and alpha and the scaled
// emissions are zero there.
double forward(const GaussianHmm& model, const EmissionTerms& terms, const SparseTransitions& sparse,
               const RowMatrix& features, Workspace& w) {
    const Index T = features.rows();
    const int K = model.states();
    w.emission.setZero(K, T);
    w.alpha.setZero(K, T);
    w.predicted.resize(K);
    w.low.resize(static_cast<size_t>(T));
    w.high.resize(static_cast<size_t>(T));
    const Kernels& kernel = kernels();
    double total = 0.0;
    int low = 0, high = K - 1;  // the states of the previous frame with alpha > 0
    for (Index t = 0; t < T; ++t) {
        double* predicted = w.predicted.data();
        if (t == 0) {
            w.predicted = model.start;
        } else {
            const int from_low = low, from_high = high;
            low = K - 1;
            high = 0;
            for (int j = from_low; j <= from_high; ++j) {
                low = std::min(low, sparse.lowest(j));
                high = std::max(high, sparse.highest(j));
            }
            forward_predict(sparse, &w.alpha(0, t - 1), low, high, predicted);
        }
        while (low <= high && !(predicted[low] > 0)) ++low;
        while (high >= low && !(predicted[high] > 0)) --high;
        if (low > high) return kNegativeInfinity;  // no state can be reached
        const int n = high - low + 1;
        double* emission = &w.emission(0, t);
        double* alpha = &w.alpha(0, t);
        kernel.dot_rows(terms.weights.row(low).data(), terms.weights.cols(), n, features.cols(),
                        features.row(t).data(), terms.constant.data() + low, emission + low);
        const double scale = forward_update(n, predicted + low, emission + low, alpha + low);
        if (scale == kNegativeInfinity) return kNegativeInfinity;
        total += scale;
        w.low[static_cast<size_t>(t)] = low;
        w.high[static_cast<size_t>(t)] = high;
        while (low < high && !(alpha[low] > 0)) ++low;  // the state of the shift has alpha > 0
        while (high > low && !(alpha[high] > 0)) --high;
    }
    return total;
}

// Scaled backward pass matching forward(): beta(t, j) = P(o_t+1..o_T-1 | s_t = j) / P(o_t+1..o_T-1 | o_0..o_t),
// and the state posteriors gamma(t, k) = P(s_t = k | O), alpha beta normalised per frame. weighted(t) = e(t)
// beta(t), the factor of xi, replaces the scaled emissions e(t) once frame t is done; it is kept below overflow
// like beta (only states forward cannot reach get near it, and their alpha is zero). Like forward(), frame t
// visits only its states low(t)..high(t); beta, gamma and weighted are zero elsewhere. With `transitions`, adds
// the expected transitions without their a_jk: sum over t of alpha(t, j) weighted(t+1, k), for the a_jk > 0
// (exact zeros stay zero).
void backward(const SparseTransitions& sparse, Index T, Workspace& w, Matrix* transitions = nullptr) {
    const int K = static_cast<int>(w.alpha.rows());
    w.beta.setZero(K, T);
    w.gamma.setZero(K, T);
    for (Index t = T - 1; t >= 0; --t) {
        const int low = w.low[static_cast<size_t>(t)], high = w.high[static_cast<size_t>(t)];
        double* beta = &w.beta(0, t);
        const double* alpha = &w.alpha(0, t);
        const double* weighted = t + 1 < T ? &w.emission(0, t + 1) : nullptr;  // weighted(t+1)
        if (t == T - 1) {
            for (int j = low; j <= high; ++j) beta[j] = 1.0;
        } else {
            for (int j = low; j <= high; ++j) {
                double sum = 0.0;
                if (transitions) {
                    const double from = alpha[j];
                    double* into = transitions->data() + j;  // column-major: (j, k) is into[k * K]
                    for (const Transition& out : sparse.from(j)) {
                        const double next = weighted[out.state];
                        sum += out.probability * next;
                        into[out.state * K] += from * next;
                    }
                } else {
                    for (const Transition& out : sparse.from(j)) sum += out.probability * weighted[out.state];
                }
                beta[j] = std::min(sum, kLargest);
            }
        }
        double* emission = &w.emission(0, t);  // becomes weighted(t), for frame t - 1
        double* gamma = &w.gamma(0, t);
        double sum = 0.0;
        for (int k = low; k <= high; ++k) {
            emission[k] = std::min(emission[k] * beta[k], kLargest);
            gamma[k] = alpha[k] * beta[k];
            sum += gamma[k];
        }
        for (int k = low; k <= high; ++k) gamma[k] /= sum;
    }
}

}  // namespace

const char* kernel_instruction_set() { return kernels().dot_rows == dot_rows_default ? "baseline" : "avx2+fma"; }

EmissionTerms::EmissionTerms(const GaussianHmm& model) {
    const Index K = model.states(), D = model.dimension();
    const RowMatrix inverse = model.variances.cwiseInverse();
    weights.resize(K, 2 * D);
    weights.leftCols(D) = model.means.cwiseProduct(inverse);
    weights.rightCols(D) = -0.5 * inverse;
    constant = -0.5 * ((model.variances.array().log() + kLogTwoPi).rowwise().sum() +
                       (model.means.array().square() * inverse.array()).rowwise().sum());
}

void emission_features(const ConstSequence& sequence, RowMatrix& features) {
    const Index D = sequence.cols();
    features.resize(sequence.rows(), 2 * D);
    features.leftCols(D) = sequence;
    features.rightCols(D) = sequence.array().square();
}

SparseTransitions::SparseTransitions(const Matrix& a)
    : into_begin_(static_cast<size_t>(a.rows()) + 1, 0), from_begin_(static_cast<size_t>(a.rows()) + 1, 0),
      lowest_(static_cast<size_t>(a.rows()), static_cast<int>(a.rows())), highest_(static_cast<size_t>(a.rows()), -1) {
    const int K = static_cast<int>(a.rows());
    for (int j = 0; j < K; ++j) {
        for (int k = 0; k < K; ++k)
            if (a(j, k) > 0) {
                from_.push_back({k, a(j, k), std::log(a(j, k))});
                lowest_[static_cast<size_t>(j)] = std::min(lowest_[static_cast<size_t>(j)], k);
                highest_[static_cast<size_t>(j)] = k;
            }
        from_begin_[static_cast<size_t>(j) + 1] = static_cast<int>(from_.size());
    }
    for (int k = 0; k < K; ++k) {
        for (int j = 0; j < K; ++j)
            if (a(j, k) > 0) into_.push_back({j, a(j, k), std::log(a(j, k))});
        into_begin_[static_cast<size_t>(k) + 1] = static_cast<int>(into_.size());
    }
}

void GaussianHmm::validate() const {
    const int K = states();
    require(K >= 1, "an HMM needs at least one state");
    require(transition.rows() == K && transition.cols() == K, "transition is ", transition.rows(), " x ",
            transition.cols(), ", expected ", K, " x ", K);
    require(means.rows() == K && variances.rows() == K && variances.cols() == means.cols(), "means are ",
            means.rows(), " x ", means.cols(), " and variances ", variances.rows(), " x ", variances.cols(),
            " for ", K, " states");
    require(means.cols() >= 1, "an HMM needs at least one output dimension");
    require((start.array() >= 0).all() && std::abs(start.sum() - 1.0) < 1e-6,
            "start probabilities must be >= 0 and sum to 1");
    for (int k = 0; k < K; ++k)
        require((transition.row(k).array() >= 0).all() && std::abs(transition.row(k).sum() - 1.0) < 1e-6,
                "transition row ", k, " must be >= 0 and sum to 1, sums to ", transition.row(k).sum());
    require(means.allFinite(), "means are not finite");
    require(variances.allFinite() && (variances.array() > 0).all(), "variances must be positive and finite");
}

void log_emission(const GaussianHmm& model, const ConstSequence& sequence, Matrix& out) {
    const EmissionTerms terms(model);
    RowMatrix features;
    emission_features(sequence, features);
    out.noalias() = features * terms.weights.transpose();
    out.rowwise() += terms.constant.transpose();
}

double log_likelihood(const GaussianHmm& model, const ConstSequence& sequence, Workspace& workspace) {
    check_sequence(model, sequence);
    if (sequence.rows() == 0) return 0.0;
    emission_features(sequence, workspace.features);
    return forward(model, EmissionTerms(model), SparseTransitions(model.transition), workspace.features, workspace);
}

double posteriors(const GaussianHmm& model, const ConstSequence& sequence, Matrix& out) {
    check_sequence(model, sequence);
    out.resize(0, model.states());
    if (sequence.rows() == 0) return 0.0;
    const SparseTransitions sparse(model.transition);
    Workspace w;
    emission_features(sequence, w.features);
    const double total = forward(model, EmissionTerms(model), sparse, w.features, w);
    if (total == kNegativeInfinity) return total;
    backward(sparse, sequence.rows(), w);
    out = w.gamma.transpose();
    return total;
}

double log_likelihood(const GaussianHmm& model, const ConstSequence& sequence) {
    Workspace workspace;
    return log_likelihood(model, sequence, workspace);
}

Decoding viterbi(const GaussianHmm& model, const ConstSequence& sequence) {
    check_sequence(model, sequence);
    Decoding result;
    const Index T = sequence.rows();
    if (T == 0) return result;
    const int K = model.states();
    const SparseTransitions sparse(model.transition);
    Matrix emission;
    log_emission(model, sequence, emission);
    Matrix delta(T, K);
    std::vector<int> back(static_cast<size_t>(T * K), -1);
    for (int k = 0; k < K; ++k)
        delta(0, k) = model.start[k] > 0 ? std::log(model.start[k]) + emission(0, k) : kNegativeInfinity;
    for (Index t = 1; t < T; ++t) {
        for (int k = 0; k < K; ++k) {
            double best = kNegativeInfinity;
            int arg = -1;
            for (const Transition& in : sparse.into(k)) {
                const double v = delta(t - 1, in.state) + in.log_probability;
                if (v > best) { best = v; arg = in.state; }
            }
            delta(t, k) = best + emission(t, k);
            back[static_cast<size_t>(t * K + k)] = arg;
        }
    }
    int state = 0;
    for (int k = 1; k < K; ++k)
        if (delta(T - 1, k) > delta(T - 1, state)) state = k;
    result.log_probability = delta(T - 1, state);
    result.states.assign(static_cast<size_t>(T), 0);
    for (Index t = T - 1; t >= 0; --t) {
        result.states[static_cast<size_t>(t)] = state;
        if (t > 0) state = back[static_cast<size_t>(t * K + state)];
        if (state < 0) break;  // impossible sequence: log_probability is -inf
    }
    return result;
}

GaussianHmm initial_model(const std::vector<ConstSequence>& sequences, const TrainingSettings& settings) {
    require(settings.states >= 1, "states must be >= 1, got ", settings.states);
    require(!sequences.empty(), "training needs at least one sequence");
    const int K = settings.states;
    const Index D = sequences.front().cols();
    Index total = 0;
    for (const auto& s : sequences) {
        require(s.cols() == D, "sequences have ", D, " and ", s.cols(), " values per frame");
        require(s.allFinite(), "a training sequence contains non-finite values");
        total += s.rows();
    }
    require(total >= 1, "training sequences are empty");
    RowMatrix sum = RowMatrix::Zero(K, D), square = RowMatrix::Zero(K, D);
    Vector count = Vector::Zero(K);
    for (const auto& s : sequences) {
        const Index T = s.rows();
        for (Index t = 0; t < T; ++t) {
            const int k = static_cast<int>(std::min<Index>(K - 1, (t * K) / std::max<Index>(T, 1)));
            sum.row(k) += s.row(t);
            square.row(k) += s.row(t).cwiseAbs2();
            count[k] += 1;
        }
    }
    if (!square.allFinite()) {  // values past about 1e154: their squares overflow, and every variance with them
        double largest = 0;
        for (const auto& s : sequences)
            if (s.size() > 0) largest = std::max(largest, s.cwiseAbs().maxCoeff());
        require(false, "the training data's values are too large for an HMM (up to ", largest,
                "): their squares overflow; scale them down");
    }
    // A state no frame fell into (sequences shorter than K) borrows the overall statistics.
    const RowMatrix overall_mean = sum.colwise().sum() / double(total);
    const RowMatrix overall_square = square.colwise().sum() / double(total);
    GaussianHmm model;
    model.means.resize(K, D);
    model.variances.resize(K, D);
    for (int k = 0; k < K; ++k) {
        const RowMatrix mean = count[k] > 0 ? RowMatrix(sum.row(k) / count[k]) : overall_mean;
        const RowMatrix second = count[k] > 0 ? RowMatrix(square.row(k) / count[k]) : overall_square;
        model.means.row(k) = mean;
        model.variances.row(k) = (second - mean.cwiseAbs2()).cwiseMax(settings.variance_floor);
    }
    model.start = Vector::Zero(K);
    model.transition = Matrix::Zero(K, K);
    if (settings.topology == Topology::kLeftToRight) {
        model.start[0] = 1.0;
        const double duration = std::max(1.0, double(total) / double(sequences.size()) / K);
        const double stay = K == 1 ? 1.0 : 1.0 - 1.0 / std::max(duration, 1.0 + 1e-9);
        for (int k = 0; k < K - 1; ++k) {
            model.transition(k, k) = stay;
            model.transition(k, k + 1) = 1.0 - stay;
        }
        model.transition(K - 1, K - 1) = 1.0;
    } else {
        model.start.setConstant(1.0 / K);
        model.transition.setConstant(1.0 / K);
    }
    return model;
}

FitResult fit(const std::vector<ConstSequence>& sequences, const TrainingSettings& settings,
              const GaussianHmm* initial) {
    require(settings.max_iterations >= 0, "max_iterations must be >= 0, got ", settings.max_iterations);
    require(settings.variance_floor > 0, "variance_floor must be > 0, got ", settings.variance_floor);
    FitResult result;
    result.model = initial ? *initial : initial_model(sequences, settings);
    GaussianHmm& model = result.model;
    model.validate();
    Index frames = 0;
    for (const auto& s : sequences) {
        check_sequence(model, s);
        frames += s.rows();
    }
    require(frames > 0, "training sequences are empty");
    const int K = model.states();
    const Index D = model.dimension();
    // The features [x, x^2] of every sequence, for every iteration: a frame's log emissions are then one dot
    // product per state, and both sufficient statistics of a state one weighted sum of its frames.
    std::vector<RowMatrix> features(sequences.size());
    for (size_t i = 0; i < sequences.size(); ++i) emission_features(sequences[i], features[i]);
    Workspace w;
    double previous = kNegativeInfinity;
    Vector start_acc(K), occupancy(K);
    Matrix transition_acc(K, K);
    RowMatrix statistics(K, 2 * D);
    std::vector<Index> first, last;  // per state: the first and last frame of the sequence it can be in
    const Kernels& kernel = kernels();
    for (int iteration = 0; iteration <= settings.max_iterations; ++iteration) {
        const SparseTransitions sparse(model.transition);
        const EmissionTerms terms(model);
        start_acc.setZero();
        occupancy.setZero();
        transition_acc.setZero();
        statistics.setZero();
        double total = 0.0;
        for (size_t i = 0; i < sequences.size(); ++i) {
            const Index T = features[i].rows();
            if (T == 0) continue;
            const double ll = forward(model, terms, sparse, features[i], w);
            require(std::isfinite(ll), "a training sequence is impossible under the current model");
            total += ll;
            if (iteration == settings.max_iterations) continue;
            backward(sparse, T, w, &transition_acc);
            start_acc += w.gamma.col(0);
            // The weights of the statistics: the posteriors, without the negligible ones
            w.gamma = (w.gamma.array() < kNegligiblePosterior).select(0.0, w.gamma);
            occupancy += w.gamma.rowwise().sum();
            // [sum gamma x, sum gamma x^2], each state over the frames from its first to its last non-zero weight
            first.assign(static_cast<size_t>(K), T);
            last.assign(static_cast<size_t>(K), -1);
            for (Index t = 0; t < T; ++t)
                for (int k = w.low[static_cast<size_t>(t)]; k <= w.high[static_cast<size_t>(t)]; ++k)
                    if (w.gamma(k, t) > 0) {
                        first[static_cast<size_t>(k)] = std::min(first[static_cast<size_t>(k)], t);
                        last[static_cast<size_t>(k)] = t;
                    }
            for (int k = 0; k < K; ++k) {
                const Index a = first[static_cast<size_t>(k)], n = last[static_cast<size_t>(k)] - a + 1;
                if (n > 0)
                    kernel.add_weighted_rows(&w.gamma(k, a), K, features[i].row(a).data(), 2 * D, n, 2 * D,
                                             statistics.row(k).data());
            }
        }
        // xi(t, j, k) = alpha(t, j) a_jk e(t+1, k) beta(t+1, k) summed over t: a_jk times backward()'s sums
        transition_acc.array() *= model.transition.array();
        result.log_likelihoods.push_back(total);
        if (iteration == settings.max_iterations) break;
        if (iteration > 0 && (total - previous) / double(frames) < settings.tolerance) {
            result.converged = true;
            break;
        }
        previous = total;
        // Re-estimation. States nobody visits keep their parameters.
        model.start = start_acc / start_acc.sum();
        for (int j = 0; j < K; ++j) {
            const double row = transition_acc.row(j).sum();
            if (row > 0) model.transition.row(j) = transition_acc.row(j) / row;
        }
        for (int k = 0; k < K; ++k) {
            if (occupancy[k] <= kOccupied) continue;
            model.means.row(k) = statistics.row(k).head(D) / occupancy[k];
            model.variances.row(k) = (statistics.row(k).tail(D) / occupancy[k] - model.means.row(k).cwiseAbs2())
                                         .cwiseMax(settings.variance_floor);
        }
        result.iterations = iteration + 1;
    }
    return result;
}

RowMatrix generate(const GaussianHmm& model, const GenerationSettings& settings) {
    model.validate();
    validate(settings);
    const int K = model.states();
    std::vector<int> path;
    int state = 0;
    for (int k = 1; k < K; ++k)
        if (model.start[k] > model.start[state]) state = k;
    std::vector<int> visits(K, 0);
    int held = 0, held_states = 0;  // to size the final state
    while (static_cast<int>(path.size()) < settings.max_length) {
        const double stay = model.transition(state, state);
        int duration;
        if (stay < 1.0) {
            duration = std::max(1, static_cast<int>(std::lround(1.0 / (1.0 - stay))));
            held += duration;
            ++held_states;
        } else {
            // A state that cannot be left has no expected duration: hold it as long as the others on average.
            duration = held_states > 0 ? std::max(1, static_cast<int>(std::lround(double(held) / held_states))) : 1;
        }
        for (int i = 0; i < duration && static_cast<int>(path.size()) < settings.max_length; ++i) path.push_back(state);
        ++visits[state];
        // Next: the likeliest other state; stop at a state that cannot be left or when the walk would loop.
        int next = -1;
        double best = 0.0;
        for (int k = 0; k < K; ++k)
            if (k != state && model.transition(state, k) > best) { best = model.transition(state, k); next = k; }
        if (next < 0 || visits[next] > 0) break;
        state = next;
    }
    const Index T = static_cast<Index>(path.size());
    RowMatrix raw(T, model.dimension());
    for (Index t = 0; t < T; ++t) raw.row(t) = model.means.row(path[static_cast<size_t>(t)]);
    return low_pass(raw, settings.smoothing);
}

RowMatrix low_pass(const RowMatrix& raw, double smoothing) {
    const Index T = raw.rows();
    // Below a hundredth of a frame the Gaussian is a single sample to double precision (exp(-0.5 / 0.01^2) is 0),
    // and a width that small squares to 0 (1e-200: the kernel became 0 / 0, every generated value NaN).
    constexpr double kNoSmoothingBelow = 0.01;
    if (smoothing < kNoSmoothingBelow || T < 2) return raw;
    // Zero-phase Gaussian low-pass; the kernel is renormalised at the ends so the endpoints do not sag.
    // Three standard deviations, but never wider than the sequence: beyond it the kernel meets no frame (and a
    // radius from a huge smoothing would overflow int; 1e9 made the kernel's size negative and segfaulted).
    const int radius = static_cast<int>(std::min<double>(std::ceil(3.0 * smoothing), double(T - 1)));
    Vector kernel(2 * radius + 1);
    for (int i = -radius; i <= radius; ++i) kernel[i + radius] = std::exp(-0.5 * i * i / (smoothing * smoothing));
    RowMatrix smooth = RowMatrix::Zero(T, raw.cols());
    for (Index t = 0; t < T; ++t) {
        double weight = 0.0;
        for (int i = -radius; i <= radius; ++i) {
            const Index u = t + i;
            if (u < 0 || u >= T) continue;
            smooth.row(t) += kernel[i + radius] * raw.row(u);
            weight += kernel[i + radius];
        }
        smooth.row(t) /= weight;
    }
    return smooth;
}

RowMatrix sample(const GaussianHmm& model, int length, std::uint64_t seed, std::vector<int>* states) {
    model.validate();
    require(length >= 0, "length must be >= 0, got ", length);
    std::mt19937_64 rng(seed);
    std::normal_distribution<double> normal(0.0, 1.0);
    const int K = model.states();
    auto draw = [&](const auto& probabilities) {
        std::discrete_distribution<int> d(probabilities.data(), probabilities.data() + K);
        return d(rng);
    };
    RowMatrix out(length, model.dimension());
    if (states) states->assign(static_cast<size_t>(length), 0);
    int state = 0;
    for (int t = 0; t < length; ++t) {
        if (t == 0) {
            const Vector start = model.start;
            state = draw(start);
        } else {
            const Vector row = model.transition.row(state).transpose();
            state = draw(row);
        }
        if (states) (*states)[static_cast<size_t>(t)] = state;
        for (int d = 0; d < model.dimension(); ++d)
            out(t, d) = model.means(state, d) + std::sqrt(model.variances(state, d)) * normal(rng);
    }
    return out;
}

double directed_distance(const GaussianHmm& model_1, const GaussianHmm& model_2,
                         const std::vector<ConstSequence>& data_2) {
    require(!data_2.empty(), "the distance needs the second model's data");
    Workspace w;
    double sum = 0.0;
    int used = 0;
    const SparseTransitions sparse_1(model_1.transition), sparse_2(model_2.transition);
    const EmissionTerms terms_1(model_1), terms_2(model_2);
    for (const auto& o : data_2) {
        if (o.rows() == 0) continue;
        check_sequence(model_1, o);
        check_sequence(model_2, o);
        emission_features(o, w.features);
        const double own = forward(model_2, terms_2, sparse_2, w.features, w);
        const double other = forward(model_1, terms_1, sparse_1, w.features, w);
        sum += (own - other) / double(o.rows());
        ++used;
    }
    require(used > 0, "the second model's data is empty");
    return sum / used;
}

double distance(const GaussianHmm& model_1, const std::vector<ConstSequence>& data_1, const GaussianHmm& model_2,
                const std::vector<ConstSequence>& data_2) {
    // Checked here, by which model, as each directed distance sees the other's data as "the second model's".
    require(model_1.dimension() == model_2.dimension(), "the models have ", model_1.dimension(), " and ",
            model_2.dimension(), " output dimensions: their distance compares models of one kind of data");
    const auto frames = [](const std::vector<ConstSequence>& data) {
        Index n = 0;
        for (const auto& o : data) n += o.rows();
        return n;
    };
    require(frames(data_1) > 0, "the first model's data has no frames: the distance needs each model's data");
    require(frames(data_2) > 0, "the second model's data has no frames: the distance needs each model's data");
    return 0.5 * (directed_distance(model_1, model_2, data_2) + directed_distance(model_2, model_1, data_1));
}

}  // namespace primctl::hmm
