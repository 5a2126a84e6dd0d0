#pragma once
// Measures what the code between start() and stop() allocates with operator new (this test binary replaces
// the global operator new: allocation_counter.cpp).
#include <cstddef>

namespace primctl::test {

struct Allocations {
    size_t total = 0;    // bytes requested
    size_t largest = 0;  // the largest single request
    size_t count = 0;
};

class AllocationCounter {
public:
    AllocationCounter();   // starts counting (this thread)
    ~AllocationCounter();  // stops
    Allocations seen() const;
};

}  // namespace primctl::test
