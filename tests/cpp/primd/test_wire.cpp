// The bounds-checking pre-decoder (cpp/primd/wire.hpp): the packets that crashed or bloated primd, then a
// seeded, bounded fuzz of every message type.
#include "wire.hpp"

#include <gtest/gtest.h>

#include <sys/wait.h>

#include <chrono>
#include <csignal>
#include <cstring>
#include <functional>
#include <random>

#include "support/allocation_counter.hpp"
#include "frame_check.hpp"
#include "primd_wire_layouts.hpp"

using namespace primd;
using Bytes = std::vector<std::uint8_t>;

namespace {

template <typename Message>
Bytes encoded(const Message& m) {
    Bytes out(static_cast<size_t>(m.getEncodedSize()));
    EXPECT_EQ(m.encode(out.data(), 0, static_cast<int>(out.size())), static_cast<int>(out.size()));
    return out;
}

void put_be(Bytes& b, size_t at, std::uint64_t v, int width) {
    for (int i = width - 1; i >= 0; --i, v >>= 8) b[at + size_t(i)] = static_cast<std::uint8_t>(v & 0xff);
}

Bytes be(std::uint64_t v, int width) {
    Bytes b(static_cast<size_t>(width));
    put_be(b, 0, v, width);
    return b;
}

Bytes concat(std::initializer_list<Bytes> parts) {
    Bytes out;
    for (const auto& p : parts) out.insert(out.end(), p.begin(), p.end());
    return out;
}

template <typename Message>
Bytes fingerprint() {
    return be(static_cast<std::uint64_t>(Message::getHash()), 8);
}

// The reproducer of issue 10: a COMMAND whose `command` length field is 0x80000000 (negative as int32).
Bytes negative_length_command() {
    return concat({fingerprint<primctl_msgs::command_t>(), be(0, 8), be(0, 8), be(0x80000000u, 4), {'a', 'b'}});
}

primctl_msgs::marker_frame_t marker_frame(int markers) {
    primctl_msgs::marker_frame_t m;
    m.utime = 1;
    m.session = 7;
    m.frame = 42;
    m.num_markers = markers;
    for (int i = 0; i < markers; ++i) {
        m.names.push_back("M" + std::to_string(i) + (i % 3 ? "_long_marker_name" : ""));
        m.positions.push_back({0.1f * float(i), -0.5f, 1.25f});
        m.valid.push_back(i % 5 != 0);
    }
    return m;
}

primctl_msgs::joint_frame_t joint_frame(int joints) {
    primctl_msgs::joint_frame_t m;
    m.utime = 2;
    m.session = 7;
    m.frame = 43;
    m.num_joints = joints;
    for (int i = 0; i < joints; ++i) {
        m.names.push_back("joint_" + std::to_string(i));
        m.positions.push_back(0.01 * i - 0.2);
    }
    for (int c = 0; c < 3; ++c) m.base_position[c] = 0.5 * c;
    m.base_orientation[0] = 1.0;
    m.base_orientation[1] = m.base_orientation[2] = m.base_orientation[3] = 0.0;
    m.base_valid = joints % 2;
    return m;
}

}  // namespace

TEST(Wire, ACommandWithANegativeStringLengthIsRefused) {
    const Bytes packet = negative_length_command();
    const wire::Verdict v = wire::check(wire::layout_of<primctl_msgs::command_t>(), packet.data(), packet.size());
    EXPECT_FALSE(v);
    EXPECT_NE(v.reason.find("-2147483648"), std::string::npos) << v.reason;
    EXPECT_NE(v.reason.find("command_t.command"), std::string::npos) << v.reason;
}

// What primd did with that packet before the pre-check: the generated decoder's `length > bytes left` test
// passes a negative length, and assign(length - 1) reads far past the packet.
TEST(WireDeathTest, TheGeneratedDecoderAloneCrashesOnANegativeStringLength) {
    GTEST_FLAG_SET(death_test_style, "threadsafe");
    const Bytes packet = negative_length_command();
    // Killed by a signal (SIGSEGV: memcpy reads 2 GiB from a 30-byte packet); returning at all would be
    // exit status 0, which the predicate refuses.
    EXPECT_EXIT(
        {
            primctl_msgs::command_t m;
            m.decode(packet.data(), 0, static_cast<int>(packet.size()));
            std::_Exit(0);
        },
        [](int status) { return WIFSIGNALED(status) && WTERMSIG(status) == SIGSEGV; }, "");
}

TEST(Wire, AZeroStringLengthIsRefusedWhereTheDecoderWouldThrow) {
    const Bytes packet =
        concat({fingerprint<primctl_msgs::command_t>(), be(0, 8), be(0, 8), be(0, 4), be(1, 4), {0}});
    EXPECT_FALSE(wire::check(wire::layout_of<primctl_msgs::command_t>(), packet.data(), packet.size()));
    primctl_msgs::command_t m;
    EXPECT_THROW(m.decode(packet.data(), 0, static_cast<int>(packet.size())), std::length_error);
}

TEST(Wire, AHugeArrayCountIsRefusedBeforeAnythingIsAllocated) {
    // 44 bytes claiming a million markers (a million names, positions and flags).
    const Bytes packet = concat({fingerprint<primctl_msgs::marker_frame_t>(), be(0, 8), be(0, 8), be(0, 8),
                                 be(1000000, 4), be(5, 4), {'a', 'b', 'c', 'd', 0}});
    {
        // Without the pre-check the decoder sizes its vectors first: 32 MB for a 44-byte packet.
        primctl::test::AllocationCounter counter;
        primctl_msgs::marker_frame_t m;
        EXPECT_LT(m.decode(packet.data(), 0, static_cast<int>(packet.size())), 0);
        EXPECT_GE(counter.seen().largest, size_t(1000000) * sizeof(std::string));
    }
    primctl::test::AllocationCounter counter;
    primctl_msgs::marker_frame_t m;
    const wire::Verdict v = wire::decode(packet.data(), packet.size(), m);
    EXPECT_FALSE(v);
    EXPECT_NE(v.reason.find("1000000"), std::string::npos) << v.reason;
    EXPECT_LT(counter.seen().largest, size_t(1024));  // the reason text only
}

TEST(Wire, CountsAndStringsOverTheTypesLimitsAreRefused) {
    const auto& markers = wire::layout_of<primctl_msgs::marker_frame_t>();
    const Bytes at_limit = encoded(marker_frame(primctl_msgs::marker_frame_t::MAX_MARKERS));
    EXPECT_TRUE(wire::check(markers, at_limit.data(), at_limit.size()));
    const Bytes over = encoded(marker_frame(primctl_msgs::marker_frame_t::MAX_MARKERS + 1));
    const wire::Verdict v = wire::check(markers, over.data(), over.size());
    EXPECT_FALSE(v);
    EXPECT_NE(v.reason.find("1025"), std::string::npos) << v.reason;

    primctl_msgs::command_t c;
    c.command = std::string(primctl_msgs::command_t::MAX_TEXT, 'x');
    const Bytes longest = encoded(c);
    EXPECT_TRUE(wire::check(wire::layout_of<primctl_msgs::command_t>(), longest.data(), longest.size()));
    c.argument = std::string(primctl_msgs::command_t::MAX_TEXT + 1, 'y');
    const Bytes too_long = encoded(c);
    const wire::Verdict w = wire::check(wire::layout_of<primctl_msgs::command_t>(), too_long.data(), too_long.size());
    EXPECT_FALSE(w);
    EXPECT_NE(w.reason.find("257 bytes"), std::string::npos) << w.reason;

    primctl_msgs::joint_frame_t j = joint_frame(3);
    j.names[1] = std::string(primctl_msgs::joint_frame_t::MAX_NAME + 1, 'n');
    const Bytes long_name = encoded(j);
    EXPECT_FALSE(wire::check(wire::layout_of<primctl_msgs::joint_frame_t>(), long_name.data(), long_name.size()));
}

TEST(Wire, TrailingBytesAMissingNulAndAWrongFingerprintAreRefused) {
    const auto& layout = wire::layout_of<primctl_msgs::command_t>();
    primctl_msgs::command_t c;
    c.command = "ping";
    Bytes packet = encoded(c);
    ASSERT_TRUE(wire::check(layout, packet.data(), packet.size()));
    Bytes longer = packet;
    longer.push_back(0);
    EXPECT_FALSE(wire::check(layout, longer.data(), longer.size()));
    primctl_msgs::command_t decoded;  // the generated decoder alone takes it
    EXPECT_EQ(decoded.decode(longer.data(), 0, static_cast<int>(longer.size())), static_cast<int>(packet.size()));
    Bytes no_nul = packet;
    no_nul[8 + 8 + 8 + 4 + 4] = 'x';  // the NUL after "ping"
    EXPECT_FALSE(wire::check(layout, no_nul.data(), no_nul.size()));
    Bytes other = packet;
    other[3] ^= 1;
    EXPECT_FALSE(wire::check(layout, other.data(), other.size()));
    EXPECT_FALSE(wire::check(layout, packet.data(), 7));
    EXPECT_FALSE(wire::check(layout, packet.data(), 0));
}

TEST(Wire, EveryMessageTypeHasALayoutAndSizedFieldsHaveLimits) {
    const auto layouts = wire::all_layouts();
    EXPECT_EQ(layouts.size(), 10u);  // one per lcmtypes/*.lcm
    for (const wire::Layout* l : layouts)
        for (int i = 0; i < l->field_count; ++i) {
            const wire::Field& f = l->fields[i];
            if (f.kind == wire::Kind::kString) {
                EXPECT_GE(f.limit, 0) << l->name << "." << f.name;
            }
            for (int d = 0; d < f.dims; ++d) {
                if (f.dim[d].count_field >= 0) {
                    EXPECT_GE(l->fields[f.dim[d].count_field].limit, 0) << l->name << "." << f.name;
                }
            }
        }
}

// ---------------------------------------------------------------------------------------------------------
// Fuzz: valid packets of every type, mutated. The pre-check plus the generated decoder must never crash,
// must consume exactly the packets they accept, and may allocate only in proportion to the packet.

namespace {

struct FuzzType {
    const wire::Layout* layout;
    std::vector<Bytes> valid;
    // check + decode (+ value checks for frames); returns false when refused.
    std::function<bool(const Bytes&)> accept;
};

template <typename Message>
FuzzType fuzz_type(std::vector<Message> samples) {
    FuzzType t;
    t.layout = &wire::layout_of<Message>();
    for (const auto& s : samples) t.valid.push_back(encoded(s));
    t.accept = [](const Bytes& b) {
        Message m;
        if (!wire::decode(b.data(), b.size(), m)) return false;
        if constexpr (std::is_same_v<Message, primctl_msgs::marker_frame_t> ||
                      std::is_same_v<Message, primctl_msgs::joint_frame_t>)
            (void)value_problem(m);
        return true;
    };
    return t;
}

std::vector<FuzzType> fuzz_types() {
    std::vector<FuzzType> types;
    primctl_msgs::command_t ping, resend, empty;
    ping.command = "ping";
    resend.command = "resend";
    resend.argument = "17";
    resend.session = 99;
    types.push_back(fuzz_type<primctl_msgs::command_t>({ping, resend, empty}));
    types.push_back(fuzz_type<primctl_msgs::marker_frame_t>({marker_frame(34), marker_frame(1), marker_frame(0)}));
    types.push_back(fuzz_type<primctl_msgs::joint_frame_t>({joint_frame(31), joint_frame(2), joint_frame(0)}));
    primctl_msgs::engine_status_t status{};
    status.state = "running";
    status.last_error = "JOINTS_IN: something";
    status.frames = 1234;
    types.push_back(fuzz_type<primctl_msgs::engine_status_t>({status}));
    primctl_msgs::state_t state{}, no_state{};
    state.sequence = 3;
    state.size = 200;
    for (int i = 0; i < 200; ++i) state.data.push_back(static_cast<std::uint8_t>(i * 7));
    types.push_back(fuzz_type<primctl_msgs::state_t>({state, no_state}));
    primctl_msgs::primitive_event_t formed{}, recognized{};
    formed.kind = primctl_msgs::primitive_event_t::FORMED;
    formed.num_members = 5;
    formed.members = {1, 2, 3, 5, 8};
    recognized.kind = primctl_msgs::primitive_event_t::RECOGNIZED;
    types.push_back(fuzz_type<primctl_msgs::primitive_event_t>({formed, recognized}));
    primctl_msgs::segment_event_t segment{};
    segment.end_frame = 100;
    types.push_back(fuzz_type<primctl_msgs::segment_event_t>({segment}));
    primctl_msgs::transition_event_t transition{};
    transition.count = 1;
    types.push_back(fuzz_type<primctl_msgs::transition_event_t>({transition}));
    primctl_msgs::recognition_event_t recognition{};
    recognition.node = 4;
    recognition.probability = 0.93;
    types.push_back(fuzz_type<primctl_msgs::recognition_event_t>({recognition}));
    primctl_msgs::prediction_event_t prediction{}, no_prediction{};
    prediction.from_node = 2;
    prediction.num_next = 3;
    prediction.next_nodes = {5, 2, 7};
    prediction.probabilities = {0.5, 0.25, 0.125};
    types.push_back(fuzz_type<primctl_msgs::prediction_event_t>({prediction, no_prediction}));
    return types;
}

Bytes mutate(const FuzzType& t, std::mt19937_64& rng, const Bytes& original) {
    Bytes b = original;
    auto pick = [&](size_t n) { return n ? size_t(rng() % n) : 0; };
    static const std::uint64_t specials[] = {0,          1,          0xffffffffffffffffull, 0x7fffffff,
                                             0x80000000, 0x7fffff00, 0xffffffff,            50000000,
                                             1025,       2,          0x8000000000000000ull, 0x7fffffffffffffffull};
    const int op = static_cast<int>(rng() % 6);
    if (op == 0) {  // bit flips, mostly after the fingerprint
        const int flips = 1 + static_cast<int>(rng() % 4);
        for (int i = 0; i < flips && !b.empty(); ++i) {
            const size_t at = (rng() % 10 == 0 || b.size() <= 8) ? pick(b.size()) : 8 + pick(b.size() - 8);
            b[at] ^= static_cast<std::uint8_t>(1u << (rng() % 8));
        }
    } else if (op == 1) {  // truncation
        b.resize(pick(b.size()));
    } else if (op == 2) {  // extension
        const size_t n = 1 + pick(64);
        for (size_t i = 0; i < n; ++i) b.push_back(static_cast<std::uint8_t>(rng()));
    } else if (op == 3 || op == 5) {  // a count or a string length replaced
        std::vector<wire::SizeAt> sizes;
        wire::check(*t.layout, original.data(), original.size(), &sizes);
        if (!sizes.empty()) {
            const wire::SizeAt s = sizes[pick(sizes.size())];
            std::uint64_t v = rng() % 3 == 0 ? rng() : specials[pick(std::size(specials))];
            if (rng() % 4 == 0) {  // near the real value
                std::uint64_t real = 0;
                for (int i = 0; i < s.width; ++i) real = (real << 8) | b[s.offset + size_t(i)];
                v = real + (rng() % 5) - 2;
            }
            put_be(b, s.offset, v, s.width);
        }
        if (op == 5) b.resize(pick(b.size() + 1));
    } else {  // a span of random bytes
        if (!b.empty()) {
            const size_t at = pick(b.size()), n = 1 + pick(std::min<size_t>(16, b.size() - at));
            for (size_t i = 0; i < n; ++i) b[at + i] = static_cast<std::uint8_t>(rng());
        }
    }
    return b;
}

}  // namespace

TEST(WireFuzz, MutatedPacketsOfEveryTypeAreRefusedOrDecodedExactlyWithBoundedAllocation) {
    constexpr int kMutations = 20000;  // per type
    const auto begin = std::chrono::steady_clock::now();
    size_t cases = 0;
    for (const FuzzType& t : fuzz_types()) {
        SCOPED_TRACE(t.layout->name);
        std::mt19937_64 rng(0x5eed0000u + std::hash<std::string>{}(t.layout->name) % 1000);
        for (const Bytes& b : t.valid) ASSERT_TRUE(t.accept(b)) << wire::check(*t.layout, b.data(), b.size()).reason;
        int accepted = 0;
        for (int i = 0; i < kMutations; ++i) {
            const Bytes& original = t.valid[size_t(i) % t.valid.size()];
            const Bytes b = mutate(t, rng, original);
            primctl::test::AllocationCounter counter;
            const bool ok = t.accept(b);
            const primctl::test::Allocations seen = counter.seen();
            accepted += ok;
            // Decoded strings and vectors hold at most what the packet holds, times the containers' overhead
            // (a 5-byte empty name is a 32-byte std::string, a 12-byte position a vector of 24 + 12 bytes).
            ASSERT_LE(seen.total, 16 * b.size() + 4096) << "mutation " << i << ", " << b.size() << " bytes";
            ++cases;
        }
        // The mutations must not all be trivially refused: some damage stays well-formed (a flipped value bit).
        EXPECT_GT(accepted, kMutations / 50);
        EXPECT_LT(accepted, kMutations);
        std::printf("%s: %d of %d mutated packets well-formed\n", t.layout->name, accepted, kMutations);
    }
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - begin).count();
    std::printf("wire fuzz: %zu cases in %.2f s (%.0f per second)\n", cases, seconds, double(cases) / seconds);
}

TEST(WireFuzz, RandomBytesWithAValidFingerprintNeverGetThroughUnchecked) {
    std::mt19937_64 rng(11);
    for (const wire::Layout* l : wire::all_layouts()) {
        for (int i = 0; i < 2000; ++i) {
            Bytes b = be(static_cast<std::uint64_t>(l->fingerprint()), 8);
            const size_t n = rng() % 200;
            for (size_t k = 0; k < n; ++k) b.push_back(static_cast<std::uint8_t>(rng() % 4 ? rng() % 3 : rng()));
            std::vector<wire::SizeAt> sizes;
            (void)wire::check(*l, b.data(), b.size(), &sizes);
            for (const auto& s : sizes) ASSERT_LE(s.offset + size_t(s.width), b.size());
        }
    }
}
