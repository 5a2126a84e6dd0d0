#pragma once
// Slow reference: the exact dynamic programme over the whole sequence, with the same state set (window s is a
// state from time s to s+N-1), costs, hand-over of expiring states and tie-breaking as the online Viterbi,
// traced back at the end.
#include <functional>
#include <limits>
#include <vector>

#include "primctl/common/types.hpp"

namespace primctl::reference {

// distance(s, t) = d(window s, window t). Returns the times at which the optimal state path switches.
inline std::vector<Index> batch_viterbi(Index T, int N, double C, const std::function<double(Index, Index)>& distance) {
    const double inf = std::numeric_limits<double>::infinity();
    std::vector<std::vector<double>> cost(T, std::vector<double>(N, inf));  // [t][L], state t-L
    enum Move : char { kStay, kSwitch, kCarryOn };
    std::vector<std::vector<char>> move(T, std::vector<char>(N, kStay));
    std::vector<Index> best_state(T, -1);
    for (Index t = 0; t < T; ++t) {
        if (t == 0) {
            cost[0][0] = distance(0, 0);
        } else {
            const Index bp = best_state[t - 1];
            const double best = cost[t - 1][t - 1 - bp];
            const double leaving = t >= N ? cost[t - 1][N - 1] : inf;  // state t-N, leaving now
            for (Index L = 0; L < N && t - L >= 0; ++L) {
                const Index s = t - L;
                const double carry_on = L == N - 1 ? leaving : inf;  // only into the next oldest state
                const double stay = L >= 1 ? cost[t - 1][L - 1] : inf;
                if (L >= 1 && stay <= best + C && stay <= carry_on) {
                    cost[t][L] = stay + distance(s, t);
                } else if (carry_on <= best + C) {
                    cost[t][L] = carry_on + distance(s, t);
                    move[t][L] = kCarryOn;
                } else {
                    cost[t][L] = best + C + distance(s, t);
                    move[t][L] = kSwitch;
                }
            }
        }
        double best = inf;
        for (Index L = 0; L < N && t - L >= 0; ++L)
            if (cost[t][L] < best) { best = cost[t][L]; best_state[t] = t - L; }
    }
    std::vector<Index> switches;
    Index state = best_state[T - 1];
    for (Index t = T - 1; t > 0; --t) {
        const char m = move[t][t - state];
        if (m == kSwitch) {
            switches.push_back(t);
            state = best_state[t - 1];
        } else if (m == kCarryOn) {
            state = t - N;
        }
    }
    return {switches.rbegin(), switches.rend()};
}

}  // namespace primctl::reference
