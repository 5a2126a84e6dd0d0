#pragma once
// Hidden Markov models with diagonal-Gaussian outputs: the encoding of motion primitives (Kulic, Takano &
// Nakamura, IJRR 2008). Observation sequences are T x D row-major matrices (one frame per row).
//
// Forward and backward work with per-frame scaling in linear probability space, each frame's emissions shifted
// by the largest among the states it can be in, so that minutes of data neither underflow nor lose precision;
// Viterbi works in log space. Transition zeros (the left-to-right structure) stay exact zeros in training. Both
// passes visit, at each frame, only the states it can be in (for a left-to-right model, those between the
// states already left behind and those not yet reachable), so training costs what those states cost.
#include <cstdint>
#include <vector>

#include "primctl/common/settings_table.hpp"
#include "primctl/common/types.hpp"

namespace primctl::hmm {

using ConstSequence = Eigen::Ref<const RowMatrix>;

struct GaussianHmm {
    Vector start;          // K, initial state probabilities
    Matrix transition;     // K x K, rows sum to 1
    RowMatrix means;       // K x D
    RowMatrix variances;   // K x D, diagonal covariances

    int states() const { return static_cast<int>(start.size()); }
    int dimension() const { return static_cast<int>(means.cols()); }
    // Throws primctl::Error naming the first inconsistency (shapes, negative or non-normalised probabilities,
    // non-positive variances).
    void validate() const;
};

enum class Topology { kLeftToRight, kErgodic };

struct TrainingSettings {
    int states = 10;
    Topology topology = Topology::kLeftToRight;
    int max_iterations = 30;
    double tolerance = 1e-4;          // stop when the mean log-likelihood per frame improves by less
    double variance_floor = 1e-4;     // lower bound of every variance (data units squared)
};

struct FitResult {
    GaussianHmm model;
    std::vector<double> log_likelihoods;  // total log-likelihood of the data before each re-estimation
    int iterations = 0;
    bool converged = false;
};

// The Gaussian terms of every state, prepared once per model so that the log densities of a whole sequence are
// one matrix product: log N(x | mu_k, diag v_k) = c_k + sum_d (x_d mu_kd / v_kd - x_d^2 / (2 v_kd)), with the
// log-normaliser c_k = -1/2 (sum_d log 2 pi v_kd + sum_d mu_kd^2 / v_kd). A sequence enters as its features
// [x, x^2] (T x 2D), which training computes once for all iterations.
struct EmissionTerms {
    RowMatrix weights;  // K x 2D: [mu / v, -1 / (2 v)]
    Vector constant;    // K: c_k
    explicit EmissionTerms(const GaussianHmm& model);
};
// features (T x 2D) = [sequence, sequence^2], resized.
void emission_features(const ConstSequence& sequence, RowMatrix& features);

// Buffers reused across calls, so that scoring on the hot path does not allocate once they have grown to the
// longest sequence. Frames are columns (K x T): each frame's states are contiguous.
struct Workspace {
    RowMatrix features;    // T x 2D, see emission_features()
    Matrix emission;       // K x T, emissions scaled by each frame's predictive probability (after the backward
                           // pass: times beta)
    Matrix alpha;          // K x T, filtered state probabilities
    Matrix beta;           // K x T, scaled backward variables
    Matrix gamma;          // K x T, state posteriors
    Vector predicted;      // K
    // T: the states frame t can be in (P(s_t | o_0..o_t-1) > 0) lie in low..high; all four matrices are zero
    // outside them
    std::vector<int> low, high;
};

// Per-frame log densities log N(x_t | mean_k, var_k), T x K.
void log_emission(const GaussianHmm& model, const ConstSequence& sequence, Matrix& out);

// The non-zero entries of a transition matrix, by destination and by origin: the forward and backward passes
// visit only these (two per state for a left-to-right model).
struct Transition {
    int state;
    double probability;
    double log_probability;
};
struct TransitionRange {
    const Transition* first;
    const Transition* last;
    const Transition* begin() const { return first; }
    const Transition* end() const { return last; }
};
class SparseTransitions {
public:
    explicit SparseTransitions(const Matrix& a);
    // into(k): the (j, a_jk) with a_jk > 0, by increasing j; from(j): the (k, a_jk) with a_jk > 0, by increasing k
    TransitionRange into(int k) const { return range(into_, into_begin_, k); }
    TransitionRange from(int j) const { return range(from_, from_begin_, j); }
    // The lowest and highest k with a_jk > 0
    int lowest(int j) const { return lowest_[static_cast<size_t>(j)]; }
    int highest(int j) const { return highest_[static_cast<size_t>(j)]; }

private:
    static TransitionRange range(const std::vector<Transition>& entries, const std::vector<int>& begin, int i) {
        const Transition* data = entries.data();
        return {data + begin[static_cast<size_t>(i)], data + begin[static_cast<size_t>(i) + 1]};
    }
    std::vector<Transition> into_, from_;
    std::vector<int> into_begin_, from_begin_;  // K + 1 offsets into into_ and from_
    std::vector<int> lowest_, highest_;
};

double log_likelihood(const GaussianHmm& model, const ConstSequence& sequence, Workspace& workspace);
double log_likelihood(const GaussianHmm& model, const ConstSequence& sequence);

// State posteriors P(s_t = k | O) (T x K, rows sum to 1) by forward-backward, written into `out`; returns
// log P(O) (-inf when the sequence is impossible under the model: `out` is then left empty).
double posteriors(const GaussianHmm& model, const ConstSequence& sequence, Matrix& out);

struct Decoding {
    double log_probability = 0;
    std::vector<int> states;
};
Decoding viterbi(const GaussianHmm& model, const ConstSequence& sequence);

// The initial model training starts from: for left-to-right, each sequence cut into K equal parts, state k
// estimated from the k-th parts, expected durations equal; for ergodic, the same means with uniform
// transitions.
GaussianHmm initial_model(const std::vector<ConstSequence>& sequences, const TrainingSettings& settings);

// The instruction set of the products of forward() and fit(): "avx2+fma" where the processor has both, else
// "baseline" (the one the library was compiled for).
const char* kernel_instruction_set();

// Baum-Welch on one or several sequences, from `initial` (or initial_model() when null). A state's means and
// variances are re-estimated when its occupancy is above 1e-12, from its posteriors of 1e-100 and more (the
// others weigh less than the rounding of a double, and are mostly slow denormal numbers).
FitResult fit(const std::vector<ConstSequence>& sequences, const TrainingSettings& settings,
              const GaussianHmm* initial = nullptr);

struct GenerationSettings {  // each field's meaning and range: its table below
    double smoothing = 2.0;
    int max_length = 100000;
};

PRIMCTL_SETTINGS_TABLE(GenerationSettings, "generation",
    PRIMCTL_SETTING(smoothing, {0, 1000}, "standard deviation (frames) of the Gaussian low-pass filter; 0: none"),
    PRIMCTL_SETTING(max_length, {1, 10000000}, "frames (under 3 hours at 1 kHz)"))
// (generate() refuses values outside these ranges.)

// Deterministic generation: from the most likely initial state, each state held for its expected duration
// 1 / (1 - a_kk) (rounded, at least one frame), then the likeliest other state, until a state that cannot
// be left (the end of a left-to-right model) has been held for the mean duration of the others, or the walk
// would return to a visited state; output the state means, low-pass filtered.
RowMatrix generate(const GaussianHmm& model, const GenerationSettings& settings = {});

// The zero-phase Gaussian low-pass of generate(): standard deviation `smoothing` frames, the kernel renormalised
// at the ends so that the endpoints do not sag; below 0.01 frame, the frames as they are.
RowMatrix low_pass(const RowMatrix& frames, double smoothing);

// A random draw of `length` frames; `states` (if given) receives the state sequence.
RowMatrix sample(const GaussianHmm& model, int length, std::uint64_t seed, std::vector<int>* states = nullptr);

// D(l1, l2) = (1/T) [log P(O2 | l2) - log P(O2 | l1)], O2 the data of model 2 (averaged over its sequences).
double directed_distance(const GaussianHmm& model_1, const GaussianHmm& model_2,
                         const std::vector<ConstSequence>& data_2);
// The symmetric distance: the mean of both directions.
double distance(const GaussianHmm& model_1, const std::vector<ConstSequence>& data_1, const GaussianHmm& model_2,
                const std::vector<ConstSequence>& data_2);

}  // namespace primctl::hmm
