#include "support/allocation_counter.hpp"

#include <cstdlib>
#include <new>

namespace {
thread_local bool counting = false;
thread_local primctl::test::Allocations allocations;

void* allocate(size_t n) {
    if (counting) {
        allocations.total += n;
        allocations.count += 1;
        if (n > allocations.largest) allocations.largest = n;
    }
    if (void* p = std::malloc(n ? n : 1)) return p;
    throw std::bad_alloc();
}
}  // namespace

void* operator new(size_t n) { return allocate(n); }
void* operator new[](size_t n) { return allocate(n); }
void* operator new(size_t n, const std::nothrow_t&) noexcept {
    try {
        return allocate(n);
    } catch (...) {
        return nullptr;
    }
}
void* operator new[](size_t n, const std::nothrow_t&) noexcept {
    try {
        return allocate(n);
    } catch (...) {
        return nullptr;
    }
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, size_t) noexcept { std::free(p); }
void operator delete[](void* p, size_t) noexcept { std::free(p); }

namespace primctl::test {
AllocationCounter::AllocationCounter() {
    allocations = Allocations{};
    counting = true;
}
AllocationCounter::~AllocationCounter() { counting = false; }
Allocations AllocationCounter::seen() const { return allocations; }
}  // namespace primctl::test
