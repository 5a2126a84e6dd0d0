// The settings field tables (cpp/include/primctl/common/settings_table.hpp): that each table is its struct,
// field for field, and what follows from a table (names, ranges, validation, text) follows the same way for all.
#include "primctl/common/settings_table.hpp"

#include <gtest/gtest.h>

#include <cstdlib>
#include <limits>
#include <set>
#include <string>

#include "primctl/engine/learner.hpp"
#include "primctl/hmm/gaussian_hmm.hpp"

using namespace primctl;

namespace {

// The shapes a settings field takes: numbers, lists, an enum and a nested table.
struct Sample {
    int count = 1;
    std::vector<double> factors;
    segmentation::InvalidFramePolicy policy = segmentation::InvalidFramePolicy::kSkip;
    clustering::TreeSettings tree;
    double weight = 0.5;
};

// The members of S in the order of its table, at strictly increasing offsets: no field twice, none out of order.
template <typename S>
void expect_table_in_declaration_order() {
    const S s{};
    const char* previous = nullptr;
    std::set<std::string> names;
    for_each_field<S>([&](const auto& f) {
        const char* at = reinterpret_cast<const char*>(&(s.*(f.member)));
        if (previous) EXPECT_LT(previous, at) << f.name;
        previous = at;
        EXPECT_TRUE(names.insert(f.name).second) << f.name;
        EXPECT_GT(std::string(f.doc).size(), 0u) << f.name;
    });
    EXPECT_EQ(names.size(), setting_names<S>().size());
}

// What validate() says of the settings: its error, or "accepted".
template <typename S>
std::string refusal(const S& settings) {
    try {
        validate(settings);
    } catch (const Error& e) {
        return e.what();
    }
    return "accepted";
}

}  // namespace

// A field the struct has and its table lacks is a compile error, through this count (for_each_field).
TEST(SettingsTable, CountsTheFieldsOfAnAggregateOfEveryShape) {
    EXPECT_EQ(detail::aggregate_field_count<Sample>(), 5u);
    EXPECT_EQ(detail::aggregate_field_count<clustering::TreeSettings>(), 20u);
    EXPECT_EQ(detail::aggregate_field_count<engine::LearnerSettings>(), 4u);  // nested tables count once
}

TEST(SettingsTable, EveryTableListsItsStructInDeclarationOrder) {
    expect_table_in_declaration_order<segmentation::SegmenterSettings>();
    expect_table_in_declaration_order<clustering::TreeSettings>();
    expect_table_in_declaration_order<engine::LearnerSettings>();
    expect_table_in_declaration_order<engine::RecognitionSettings>();
    expect_table_in_declaration_order<hmm::GenerationSettings>();
}

TEST(SettingsTable, EveryNumberHasARangeThatAllowsItsDefault) {
    const auto check = [](const auto& defaults) {
        using S = std::decay_t<decltype(defaults)>;
        for_each_field<S>([&](const auto& f) {
            using T = typename std::decay_t<decltype(f)>::Type;
            if constexpr (std::is_arithmetic_v<T>) EXPECT_TRUE(f.bounds.has_value()) << f.name;
        });
        EXPECT_NO_THROW(validate(defaults));
    };
    check(segmentation::SegmenterSettings{1});  // input_width has no usable default: the recording decides it
    check(clustering::TreeSettings{});
    check(engine::LearnerSettings{});
    check(engine::RecognitionSettings{});
    check(hmm::GenerationSettings{});
}

TEST(SettingsTable, ValidateNamesTheFieldTheValueAndTheRange) {
    clustering::TreeSettings t;
    t.tightness = 1.0;
    EXPECT_EQ(refusal(t), "tightness = 1 is out of range (0, 1)");
    segmentation::SegmenterSettings s;
    s.input_width = 2;
    s.channel_scale = {1.0, std::numeric_limits<double>::infinity()};
    EXPECT_EQ(refusal(s), "channel_scale[1] = inf is out of range [-1000000, 1000000]");
}

TEST(SettingsTable, ValidateChecksTheRulesBetweenFieldsAfterTheRanges) {
    clustering::TreeSettings t;
    t.max_kept_exemplars = 10;  // below max_exemplars = 20
    EXPECT_EQ(refusal(t), "max_kept_exemplars (10) must be >= max_exemplars (20)");
    t.max_nodes = 0;
    EXPECT_EQ(refusal(t), "max_nodes = 0 is out of range [1, 100000]");
    size_t rules = 0;
    for_each_rule<clustering::TreeSettings>([&](const auto&) { ++rules; });
    EXPECT_EQ(rules, 2u);
    for_each_rule<engine::LearnerSettings>([&](const auto&) { ++rules; });  // none
    EXPECT_EQ(rules, 2u);
}

TEST(SettingsTable, EnumValuesByName) {
    using segmentation::InvalidFramePolicy;
    EXPECT_STREQ(enum_name(InvalidFramePolicy::kHold), "hold");
    EXPECT_EQ(enum_value<InvalidFramePolicy>("skip"), InvalidFramePolicy::kSkip);
    EXPECT_FALSE(enum_value<InvalidFramePolicy>("Skip").has_value());
    EXPECT_EQ(enum_names_text<InvalidFramePolicy>(), "'skip', 'hold'");
}

TEST(SettingsTable, TextHasEveryFieldUnderItsTableAndNumbersThatReadBackExactly) {
    engine::LearnerSettings s;
    s.segmentation.channels = {0, 2, 5};
    s.segmentation.channel_scale = {0.1, -1e-300, 5e-324};
    s.segmentation.invalid_frames = segmentation::InvalidFramePolicy::kHold;
    s.tree.accept_factor = 1.0 / 3.0;
    s.tree.variance_floor = 2.0;
    const std::string text = settings_text(s);
    EXPECT_NE(text.find("segmentation.channels = 0,2,5\n"), std::string::npos) << text;
    EXPECT_NE(text.find("segmentation.channel_scale = 0.1,-1e-300,5e-324\n"), std::string::npos) << text;
    EXPECT_NE(text.find("segmentation.invalid_frames = hold\n"), std::string::npos) << text;
    // A number that may have a fraction looks like one.
    EXPECT_NE(text.find("tree.variance_floor = 2.0\n"), std::string::npos) << text;
    EXPECT_NE(text.find("learner.max_segment_frames = 900\n"), std::string::npos) << text;
    EXPECT_NE(text.find("recognition.max_leaves = 32\n"), std::string::npos) << text;
    const auto at = text.find("tree.accept_factor = ") + std::string("tree.accept_factor = ").size();
    EXPECT_EQ(std::strtod(text.c_str() + at, nullptr), 1.0 / 3.0);
    size_t lines = 0;
    for (char c : text) lines += c == '\n';
    EXPECT_EQ(lines, setting_names<segmentation::SegmenterSettings>().size() +
                         setting_names<clustering::TreeSettings>().size() +
                         setting_names<engine::RecognitionSettings>().size() + 1);
}
