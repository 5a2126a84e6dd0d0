#pragma once
// Generation that keeps a primitive's dynamics: its medoid exemplar (by DTW distance) time-warped, state by
// state, to the exemplars' mean duration of each state. generate() (gaussian_hmm.hpp) outputs the state means
// instead: the poses a motion passes through, held, without the movement between them.
#include <utility>
#include <vector>

#include "primctl/common/types.hpp"
#include "primctl/hmm/gaussian_hmm.hpp"

namespace primctl::hmm {

// Dynamic time warping (Sakoe & Chiba 1978; steps (1,0), (0,1), (1,1), no band): the cheapest monotone
// alignment of a and b that pairs their first and their last frames, by the sum of the aligned frames'
// Euclidean distances; that sum divided by its number of pairs: a mean distance per aligned pair of frames, in
// the frames' units, comparable between sequences of different lengths.
// Both need at least one frame and the same width.
double dtw_distance(const ConstSequence& a, const ConstSequence& b);

struct DtwAlignment {
    double distance = 0;                           // as dtw_distance()
    std::vector<std::pair<Index, Index>> path;     // the aligned pairs (frame of a, frame of b), in order
};
// The same alignment with its path (O(T1 T2) memory).
DtwAlignment dtw_alignment(const ConstSequence& a, const ConstSequence& b);

// The exemplar whose DTW distances to the others sum least (the first of equals); 0 for a single exemplar.
int medoid_exemplar(const std::vector<ConstSequence>& exemplars);

struct ExemplarGeneration {
    RowMatrix frames;         // (T, D): the medoid's frames, warped (and averaged with the other exemplars')
    RowMatrix carried;        // (T, E): the medoid's carried values warped alike (0 columns when none given)
    std::vector<int> states;  // the state each generated frame was taken from
    int medoid = 0;
};

// Every exemplar is Viterbi-decoded with the model; each run of one state in those paths is a duration of that
// state. The medoid's runs are then resampled (linear interpolation, frame centres aligned) to their state's
// mean duration, all scaled so that the total is the exemplars' median length (rounding carried from run to
// run). With several exemplars the frames are then refined by DTW barycenter averaging (a few rounds): each the
// mean of the exemplars' frames DTW aligns to it, so the poses are the exemplars' common ones and the timing the
// warp's. `carried` (optional) holds values that go with the medoid but are not its features, e.g. root motion,
// at any rate: its row r is taken to be at r / rows of the medoid's span, and it is warped with the same time
// map. Output low-pass filtered as generate() (settings.smoothing); settings.max_length bounds the length.
ExemplarGeneration generate_from_exemplars(const GaussianHmm& model, const std::vector<ConstSequence>& exemplars,
                                           int medoid, const ConstSequence* carried = nullptr,
                                           const GenerationSettings& settings = {});

}  // namespace primctl::hmm
