// primd's configuration reader (cpp/primd/config.cpp): every field of the learner's settings read back from the
// text the controller writes (primctl::settings_text), and a bad or missing one refused by name.
#include "config.hpp"
#include "engine_node.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <optional>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

#include "primctl/common/error.hpp"
#include "primctl/common/settings_table.hpp"

namespace {

primd::ConfigFile config_of(const std::string& text) {
    // One file per process: ctest runs the tests of this file at once (-j), each in its own process.
    const std::string path = ::testing::TempDir() + "primd_config_test_" + std::to_string(::getpid()) + ".conf";
    std::ofstream(path) << text;
    primd::ConfigFile config = primd::ConfigFile::read(path);
    std::remove(path.c_str());
    return config;
}

std::string refusal(const std::string& text) {
    try {
        primd::learner_settings(config_of(text));
    } catch (const primctl::Error& e) {
        return e.what();
    }
    return "";
}

bool allowed(const std::optional<primctl::Bounds>& b, double v) {
    if (!b) return true;
    return (b->min_open ? v > b->min : v >= b->min) && (b->max_open ? v < b->max : v <= b->max);
}

// Every field of S (and its nested tables) away from its default, to a value it allows, whatever fields S has.
template <typename S>
void move_off_defaults(S& settings) {
    primctl::for_each_field<S>([&](const auto& f) {
        auto& v = settings.*(f.member);
        using T = std::decay_t<decltype(v)>;
        if constexpr (primctl::has_settings_table<T>) move_off_defaults(v);
        else if constexpr (std::is_same_v<T, int>)
            v = allowed(f.bounds, v + 3) ? v + 3 : allowed(f.bounds, v - 1) ? v - 1 : v + 1;
        // A mirror map is a value for each of the segments' three (segmentation.channels below), signs 1 or -1.
        else if constexpr (std::is_same_v<T, std::vector<int>>)
            v = std::string_view(f.name) == "mirror_of" ? std::vector<int>{2, 1, 0} : std::vector<int>{6, 0, 3};
        else if constexpr (std::is_same_v<T, std::vector<double>>)
            v = std::string_view(f.name) == "mirror_sign" ? std::vector<double>{1.0, -1.0, 1.0}
                                                          : std::vector<double>{0.1, 1.0 / 3.0, -2.5e-7};
        else if constexpr (std::is_same_v<T, double>)  // no short binary form; else halfway to the lower end
            v = allowed(f.bounds, v * 1.1 + 1.0 / 3.0) ? v * 1.1 + 1.0 / 3.0 : (v + f.bounds->min) / 2;
        else if constexpr (std::is_enum_v<T>) {
            for (const auto& [value, name] : enum_names(T{}))
                if (value != v) {
                    v = value;
                    break;
                }
        } else static_assert(sizeof(T) == 0, "a settings field of a type this test cannot move");
    });
}

primctl::engine::LearnerSettings unusual_settings() {
    primctl::engine::LearnerSettings s;
    move_off_defaults(s);
    return s;
}

std::vector<std::string> lines_of(const std::string& text) {
    std::vector<std::string> out;
    for (size_t at = 0; at < text.size();) {
        const size_t end = text.find('\n', at);
        out.push_back(text.substr(at, end - at));
        at = end + 1;
    }
    return out;
}

}  // namespace

TEST(PrimdConfig, ReadsBackEveryFieldOfTheTextTheControllerWrites) {
    const primctl::engine::LearnerSettings s = unusual_settings();
    const std::string text = primctl::settings_text(s);
    const primctl::engine::LearnerSettings read = primd::learner_settings(config_of(text));
    EXPECT_EQ(primctl::settings_text(read), text);
    // And none of them at its default: the comparison covers every field.
    const auto moved = lines_of(text), defaults = lines_of(primctl::settings_text(primctl::engine::LearnerSettings{}));
    ASSERT_EQ(moved.size(), defaults.size());
    for (size_t i = 0; i < moved.size(); ++i) EXPECT_NE(moved[i], defaults[i]);
}

TEST(PrimdConfig, ListsMayBeLeftOutEverythingElseMustBeThere) {
    const std::string text = primctl::settings_text(unusual_settings());
    const auto without = [&](const std::string& key) {
        std::string out;
        for (size_t at = 0; at < text.size();) {
            const size_t end = text.find('\n', at) + 1;
            if (text.compare(at, key.size() + 3, key + " = ") != 0) out += text.substr(at, end - at);
            at = end;
        }
        return out;
    };
    EXPECT_TRUE(primd::learner_settings(config_of(without("segmentation.channels"))).segmentation.channels.empty());
    for (const std::string key : {"segmentation.window_length", "segmentation.invalid_frames", "tree.tightness",
                                  "learner.max_segment_frames"})
        EXPECT_NE(refusal(without(key)).find("the setting '" + key + "' is missing"), std::string::npos) << key;
}

TEST(PrimdConfig, ABadValueIsRefusedNamingTheSetting) {
    const std::string text = primctl::settings_text(unusual_settings());
    const std::pair<const char*, const char*> cases[] = {
        {"segmentation.invalid_frames = Hold", "segmentation.invalid_frames must be one of 'skip', 'hold', got 'Hold'"},
        {"segmentation.channels = 1,2.5", "segmentation.channels = '1,2.5': '2.5' is not an integer"},
        {"segmentation.channels = 1,99999999999", "'99999999999' is not an integer"},
        {"segmentation.channel_scale = 0.5,x", "segmentation.channel_scale = '0.5,x': 'x' is not a number"},
        {"tree.max_nodes = 2.5", "tree.max_nodes = 2.5 is not an integer"},
        {"tree.max_nodes = 4294967296", "tree.max_nodes = 4294967296 is out of range"},
    };
    for (const auto& [line, message] : cases) {
        const std::string got = refusal(text + line + "\n");
        EXPECT_NE(got.find(message), std::string::npos) << line << ": " << got;
    }
}

TEST(PrimdConfig, ReadsBackAValueTooSmallForADoublesFullPrecision) {
    // A subnormal value (recognition.sharpness = 5e-324, within its range (0, 1e6]) is what learn takes and the
    // controller writes; primd refused it as "not a number" (std::stod throws on underflow), and the session
    // ended as an engine that stopped at once. A value beyond a double's range is still refused.
    primctl::engine::LearnerSettings s;
    s.recognition.sharpness = 5e-324;
    s.segmentation.channel_scale = {1e-310, 0.5};
    const std::string text = primctl::settings_text(s);
    const primctl::engine::LearnerSettings read = primd::learner_settings(config_of(text));
    EXPECT_EQ(read.recognition.sharpness, 5e-324);
    EXPECT_EQ(read.segmentation.channel_scale, s.segmentation.channel_scale);
    EXPECT_NE(refusal(text + "recognition.sharpness = 1e999\n").find("recognition.sharpness = '1e999' is not a number"),
              std::string::npos);
    EXPECT_NE(refusal(text + "segmentation.channel_scale = 1e999\n").find("'1e999' is not a number"),
              std::string::npos);
}

TEST(PrimdConfig, TheLearnerRunsWithWhatTheFileSays) {
    primctl::engine::LearnerSettings s = unusual_settings();
    s.segmentation.input_width = 7;  // channels 6, 0, 3 are columns of it
    const std::string text = primctl::settings_text(s);
    EXPECT_EQ(primd::running_settings_text(config_of(text)), text);
    try {
        primd::running_settings_text(config_of(text + "tree.max_exemplars = 3\n"));
        FAIL();
    } catch (const primctl::Error& e) {
        const std::string expected =
            "max_exemplars (3) must be >= min_group_size (" + std::to_string(s.tree.min_group_size) + ")";
        EXPECT_EQ(e.what(), expected);
    }
}

// An engine on a robot (primctl start --robot): its retarget map, the joints it learns and the [retarget]
// table, as engine_config.py's robot_config_lines writes them.
namespace {
std::string robot_text(const std::string& extra) {
    primctl::engine::LearnerSettings learner;
    learner.segmentation.input_width = 2;
    primctl::kinematics::RetargetSettings retarget;
    retarget.planted_weight = 7.5;
    return "input = joints\nmodel = human.urdf\n" + primctl::settings_text(learner) + primctl::settings_text(retarget) +
           "robot.name = biped\nrobot.urdf = biped.urdf\nrobot.joints = lknee,rknee\n"
           "robot.body = pelvis pelvis base - 2.0 1.0 auto\n"
           "robot.body = left_hand lhand lhand_link left_forearm 1.0 0.1 parent\n"
           "robot.foot = left_foot -0.05 0.04 -0.08 0.12 -0.04 -0.08\n" + extra;
}

std::string robot_refusal(const std::string& extra) {
    try {
        primd::node_settings(config_of(robot_text(extra)));
    } catch (const primctl::Error& e) {
        return e.what();
    }
    return "";
}
}  // namespace

TEST(PrimdConfig, ReadsARobotsMapJointsAndRetargetSettings) {
    const primd::EngineNodeSettings s = primd::node_settings(config_of(robot_text("")));
    EXPECT_EQ(s.model_file, "human.urdf");  // joint input on a robot: the human body model's frames
    const primd::RobotSettings& r = s.robot;
    EXPECT_EQ(r.name, "biped");
    EXPECT_EQ(r.urdf_file, "biped.urdf");
    EXPECT_EQ(r.learned_joints, (std::vector<std::string>{"lknee", "rknee"}));
    ASSERT_EQ(r.map.bodies.size(), 2u);
    EXPECT_EQ(r.map.bodies[0].parent, "");
    EXPECT_EQ(r.map.bodies[0].robot_link, "base");
    EXPECT_EQ(r.map.bodies[1].parent, "left_forearm");
    EXPECT_EQ(r.map.bodies[1].align, primctl::kinematics::KeyBody::Align::kParent);
    EXPECT_DOUBLE_EQ(r.map.bodies[1].orientation_weight, 0.1);
    ASSERT_EQ(r.map.feet.size(), 1u);
    ASSERT_EQ(r.map.feet[0].sole.size(), 2u);
    EXPECT_DOUBLE_EQ(r.map.feet[0].sole[1].x(), 0.12);
    EXPECT_DOUBLE_EQ(r.retarget.planted_weight, 7.5);
}

TEST(PrimdConfig, ReadsTheHumanPoseMatchedWithTheRobotsRest) {
    EXPECT_TRUE(primd::node_settings(config_of(robot_text(""))).robot.human_rest.empty());  // the zero pose
    const primd::RobotSettings r =
        primd::node_settings(config_of(robot_text("robot.human_rest = 0 0 0 1 0 0 0 0 -1 0 1 0 0.5 -0.25\n"))).robot;
    ASSERT_EQ(r.human_rest.size(), 14u);
    EXPECT_DOUBLE_EQ(r.human_rest[8], -1.0);
    EXPECT_DOUBLE_EQ(r.human_rest[13], -0.25);
    EXPECT_NE(robot_refusal("robot.human_rest = 0 0 x\n").find("robot.human_rest '0 0 x' is not 'x y z', 9 rotation "
                                                               "values and a value per joint"),
              std::string::npos);
}

TEST(PrimdConfig, ABrokenRobotLineIsRefusedQuotingIt) {
    EXPECT_NE(robot_refusal("robot.body = hand lhand\n").find("robot.body line 'hand lhand' is not 'name human_link"),
              std::string::npos);
    EXPECT_NE(robot_refusal("robot.body = a b c - 1 0 sideways\n").find("align must be auto, bone, parent or rest, got "
                                                                         "'sideways'"),
              std::string::npos);
    EXPECT_NE(robot_refusal("robot.foot = right_foot 0.1 x 0\n").find("robot.foot line 'right_foot 0.1 x 0' is not"),
              std::string::npos);
    EXPECT_NE(robot_refusal("retarget.max_iterations = 0\n").find("max_iterations = 0 is out of range"),
              std::string::npos);
}

namespace {
std::string markers_text(const std::string& extra) {
    return "input = markers\nmodel = human.urdf\n" + primctl::settings_text(primctl::engine::LearnerSettings{}) +
           primctl::settings_text(primctl::kinematics::IkSettings{}) + "marker = LFHD head 0.1 0.05 0.07 1\n" + extra;
}

std::string markers_refusal(const std::string& extra) {
    try {
        primd::node_settings(config_of(markers_text(extra)));
    } catch (const primctl::Error& e) {
        return e.what();
    }
    return "";
}
}  // namespace

// A lab's stream with another up axis: the rotation into the model's frame, as the controller writes it (nine
// numbers, its rows; the last one at the end of its line was read as a failure before: every rotation refused).
TEST(PrimdConfig, ReadsTheRotationOfALabsMarkersIntoTheModelsFrame) {
    EXPECT_TRUE(primd::node_settings(config_of(markers_text(""))).lab_to_model.isIdentity(0.0));
    const Eigen::Matrix3d r =
        primd::node_settings(config_of(markers_text("markers.lab_to_model = 0.0 1.0 0.0 0.0 0.0 1.0 1.0 0.0 0.0\n")))
            .lab_to_model;
    EXPECT_EQ(r * Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(0, 1, 0));  // the lab's Z up is the model's Y
    EXPECT_NE(markers_refusal("markers.lab_to_model = 0 1 0 0 0 1 1 0\n").find("is not nine numbers"),
              std::string::npos);
    EXPECT_NE(markers_refusal("markers.lab_to_model = 0 1 0 0 0 1 1 0 0 7\n").find("is not nine numbers"),
              std::string::npos);
    EXPECT_NE(markers_refusal("markers.lab_to_model = 1 0 0 0 1 0 0 0 -1\n").find("is not a rotation"),
              std::string::npos);  // a mirror
    EXPECT_NE(markers_refusal("markers.lab_to_model = 2 0 0 0 1 0 0 0 1\n").find("is not a rotation"),
              std::string::npos);
}

// A lab's stream naming its markers with white space in them (a subject "Skeleton 001"): the controller writes
// such a name percent-encoded in its marker line (space as %20, '%' as %25), which primd reads back.
TEST(PrimdConfig, ReadsPercentEncodedMarkerNames) {
    const auto settings = primd::node_settings(config_of(markers_text(
        "marker = Skeleton%20001:RFHD head 0 0 0 1\nmarker = 100%25%09tab head 0 0 0 1\n")));
    ASSERT_EQ(settings.markers.size(), 3u);
    EXPECT_EQ(settings.markers[0].name, "LFHD");
    EXPECT_EQ(settings.markers[1].name, "Skeleton 001:RFHD");
    EXPECT_EQ(settings.markers[2].name, "100%\ttab");
    EXPECT_NE(markers_refusal("marker = bad%2 head 0 0 0 1\n").find("marker name 'bad%2'"), std::string::npos);
    EXPECT_NE(markers_refusal("marker = bad%zz head 0 0 0 1\n").find("marker name 'bad%zz'"), std::string::npos);
}
