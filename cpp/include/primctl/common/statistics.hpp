#pragma once
// Small order statistics the core shares.
#include <algorithm>
#include <vector>

namespace primctl {

// The median of `values` taken as the upper of the two middle ones for an even count (an element of the data,
// no averaging); 0 when there are none.
inline double median(std::vector<double> values) {
    if (values.empty()) return 0.0;
    const auto middle = values.begin() + static_cast<long>(values.size() / 2);
    std::nth_element(values.begin(), middle, values.end());
    return *middle;
}

}  // namespace primctl
