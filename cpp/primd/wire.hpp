#pragma once
// Bounds-checking pre-decoder of LCM packets. lcm-gen's C++ decoders trust what they read: a string length
// of 0x80000000 passes their `length > bytes left` test (it is negative) and memcpy reads 2 GiB (primd
// segfaulted), a length of 0 asks for a string of -1 bytes, and arrays are resized to the count read before
// anything checks that the packet holds them (num_markers = 50,000,000 made primd allocate 7.4 GB). check()
// walks a packet's wire layout first and refuses it unless every string and array fits in the bytes left and
// within the message type's limits, so that the generated decode() only ever sees packets it reads correctly,
// allocating no more than the packet could hold.
//
// The layouts are generated from lcmtypes/*.lcm at build time (wire_layouts.py -> primd_wire_layouts.hpp),
// the limits being the types' MAX_* constants; this file is the generic walker.
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace primd::wire {

enum class Kind { kInt8, kInt16, kInt32, kInt64, kFloat, kDouble, kBoolean, kByte, kString };

struct Dim {
    std::int64_t fixed;  // the size when count_field < 0
    int count_field;     // index of the earlier integer field holding the size, or -1
};

struct Field {
    const char* name;
    Kind kind;
    int dims;        // 0 for a scalar
    Dim dim[4];
    // Strings: the longest accepted (bytes, NUL not counted). An integer field that sizes an array: the
    // largest accepted value. -1: none (any value of the type).
    std::int64_t limit;
};

struct Layout {
    const char* name;
    std::int64_t (*fingerprint)();
    const Field* fields;
    int field_count;
};

// The layout of a generated message type (specialised in primd_wire_layouts.hpp).
template <typename Message>
const Layout& layout_of();

// Where a size sits in an encoded packet (a count field or a string's length), for tests that damage them.
struct SizeAt {
    size_t offset;
    int width;  // bytes: 1, 2, 4 or 8 (big-endian)
};

struct Verdict {
    bool ok = true;
    std::string reason;  // why not, with the offending value ("" when ok)
    explicit operator bool() const { return ok; }
};

// Walks `data` as one message of `layout`: fingerprint, fields in order, counts and strings checked before
// they are used, no trailing bytes. `sizes`, when given, receives where the counts and string lengths are.
Verdict check(const Layout& layout, const std::uint8_t* data, size_t size, std::vector<SizeAt>* sizes = nullptr);

// check() then the generated decoder, which must then consume the packet exactly.
template <typename Message>
Verdict decode(const void* data, size_t size, Message& message) {
    Verdict v = check(layout_of<Message>(), static_cast<const std::uint8_t*>(data), size);
    if (!v) return v;
    const int used = message.decode(data, 0, static_cast<int>(size));
    if (used != static_cast<int>(size)) {
        v.ok = false;
        v.reason = std::string(layout_of<Message>().name) + ": the decoder refused a packet the walker accepted";
    }
    return v;
}

}  // namespace primd::wire
