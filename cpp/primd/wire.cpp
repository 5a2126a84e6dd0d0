#include "wire.hpp"

#include <limits>
#include <sstream>

namespace primd::wire {

namespace {

int width_of(Kind kind) {
    switch (kind) {
        case Kind::kInt8:
        case Kind::kBoolean:
        case Kind::kByte: return 1;
        case Kind::kInt16: return 2;
        case Kind::kInt32:
        case Kind::kFloat: return 4;
        case Kind::kInt64:
        case Kind::kDouble: return 8;
        case Kind::kString: return 0;
    }
    return 0;
}

bool is_integer(Kind kind) {
    return kind == Kind::kInt8 || kind == Kind::kInt16 || kind == Kind::kInt32 || kind == Kind::kInt64;
}

// Big-endian signed integer of `width` bytes.
std::int64_t read_int(const std::uint8_t* p, int width) {
    std::uint64_t v = 0;
    for (int i = 0; i < width; ++i) v = (v << 8) | p[i];
    // Sign-extend from the field's width (two's complement on the wire).
    const int shift = 64 - 8 * width;
    return shift == 0 ? static_cast<std::int64_t>(v) : static_cast<std::int64_t>(v << shift) >> shift;
}

class Walk {
public:
    Walk(const Layout& layout, const std::uint8_t* data, size_t size, std::vector<SizeAt>* sizes)
        : layout_(layout), data_(data), size_(size), sizes_(sizes) {}

    Verdict run() {
        if (layout_.field_count > kMaxFields) return fail("a layout of ", layout_.field_count, " fields");
        if (size_ > size_t(std::numeric_limits<int>::max())) return fail("packet of ", size_, " bytes");
        if (left() < 8) return fail("packet of ", size_, " bytes has no fingerprint");
        const std::int64_t fingerprint = read_int(data_, 8);
        if (fingerprint != layout_.fingerprint()) return fail("fingerprint ", fingerprint, " is not this type's");
        at_ = 8;
        for (int i = 0; i < layout_.field_count; ++i) {
            Verdict v = field(i);
            if (!v) return v;
        }
        if (at_ != size_) return fail(size_ - at_, " bytes after the end of the message");
        return Verdict{};
    }

private:
    size_t left() const { return size_ - at_; }

    template <typename... Parts>
    Verdict fail(const Parts&... parts) const {
        std::ostringstream out;
        out << layout_.name;
        if (field_ >= 0) out << "." << layout_.fields[field_].name;
        out << ": ";
        (out << ... << parts);
        return Verdict{false, out.str()};
    }

    Verdict field(int i) {
        field_ = i;
        const Field& f = layout_.fields[i];
        // Elements: the product of the dimensions, each already range-checked where it was read (a count field
        // is >= 0 and within its limit), kept below the packet size so the product cannot overflow.
        std::uint64_t count = 1;
        for (int d = 0; d < f.dims; ++d) {
            const std::int64_t n = f.dim[d].count_field >= 0 ? values_[size_t(f.dim[d].count_field)] : f.dim[d].fixed;
            if (n < 0) return fail("size ", n, " is negative");
            count *= static_cast<std::uint64_t>(n);
            if (count > size_) return fail(count, " elements cannot fit in ", left(), " bytes left");
        }
        if (f.kind == Kind::kString) return strings(f, count);
        const std::uint64_t bytes = count * std::uint64_t(width_of(f.kind));
        if (bytes > left()) return fail(count, " elements need ", bytes, " bytes, ", left(), " left");
        if (f.dims == 0 && is_integer(f.kind)) {
            const std::int64_t v = read_int(data_ + at_, width_of(f.kind));
            values_[size_t(i)] = v;
            if (f.limit >= 0) {
                if (sizes_) sizes_->push_back({at_, width_of(f.kind)});
                if (v < 0 || v > f.limit) return fail("size ", v, " is outside [0, ", f.limit, "]");
            }
        }
        at_ += size_t(bytes);
        return Verdict{};
    }

    Verdict strings(const Field& f, std::uint64_t count) {
        // Each string is at least its length and its NUL.
        if (count > left() / 5) return fail(count, " strings cannot fit in ", left(), " bytes left");
        for (std::uint64_t k = 0; k < count; ++k) {
            if (left() < 4) return fail("string ", k, " has no length (", left(), " bytes left)");
            if (sizes_) sizes_->push_back({at_, 4});
            const std::int64_t length = read_int(data_ + at_, 4);  // NUL included
            at_ += 4;
            if (length < 1) return fail("string ", k, " has length ", length, " (at least 1: the NUL)");
            if (length - 1 > f.limit)
                return fail("string ", k, " of ", length - 1, " bytes is over the limit of ", f.limit);
            if (std::uint64_t(length) > left())
                return fail("string ", k, " of length ", length, ", ", left(), " bytes left");
            if (data_[at_ + size_t(length) - 1] != 0) return fail("string ", k, " does not end with its NUL");
            at_ += size_t(length);
        }
        return Verdict{};
    }

    const Layout& layout_;
    const std::uint8_t* data_;
    size_t size_;
    std::vector<SizeAt>* sizes_;
    // Integer scalars read so far, by field index (array sizes): on the stack, as a packet's walk is on primd's
    // real-time path and must not allocate (wire_layouts.py refuses types with more fields).
    static constexpr int kMaxFields = 64;
    std::int64_t values_[kMaxFields] = {};
    size_t at_ = 0;
    int field_ = -1;
};

}  // namespace

Verdict check(const Layout& layout, const std::uint8_t* data, size_t size, std::vector<SizeAt>* sizes) {
    return Walk(layout, data, size, sizes).run();
}

}  // namespace primd::wire
