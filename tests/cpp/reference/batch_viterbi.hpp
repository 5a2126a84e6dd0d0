#pragma once
// Slow reference: the exact dynamic programme over the whole sequence, with the same state set (window s is a
// state from time s to s+N-1), costs and tie-breaking as the online Viterbi, traced back at the end.
#include <functional>
#include <limits>
#include <vector>

#include "primctl/common/types.hpp"

namespace primctl::reference {

// distance(s, t) = d(window s, window t). Returns the times at which the optimal state path switches.
inline std::vector<Index> batch_viterbi(Index T, int N, double C, const std::function<double(Index, Index)>& distance) {
    const double inf = std::numeric_limits<double>::infinity();
    std::vector<std::vector<double>> cost(T, std::vector<double>(N, inf));  // [t][L], state t-L
    std::vector<std::vector<char>> switched(T, std::vector<char>(N, 0));
    std::vector<Index> best_state(T, -1);
    for (Index t = 0; t < T; ++t) {
        if (t == 0) {
            cost[0][0] = distance(0, 0);
        } else {
            const Index bp = best_state[t - 1];
            const double best = cost[t - 1][t - 1 - bp];
            for (Index L = 0; L < N && t - L >= 0; ++L) {
                const Index s = t - L;
                const double stay = (L >= 1 && L - 1 < N) ? cost[t - 1][L - 1] : inf;
                if (L >= 1 && stay <= best + C) {
                    cost[t][L] = stay + distance(s, t);
                } else {
                    cost[t][L] = best + C + distance(s, t);
                    switched[t][L] = 1;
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
        if (switched[t][t - state]) {
            switches.push_back(t);
            state = best_state[t - 1];
        }
    }
    return {switches.rbegin(), switches.rend()};
}

}  // namespace primctl::reference
