#pragma once
// primd's configuration file, written by the controller (primctl start): one `key = value` per line, `#`
// comments; repeated keys accumulate (markers). Every setting is written out by the controller, so defaults
// live in one place (the core's settings structs, which the Python configuration mirrors).
#include <map>
#include <string>
#include <vector>

#include "primctl/engine/learner.hpp"
#include "primctl/kinematics/marker_ik.hpp"
#include "primctl/kinematics/retarget.hpp"

namespace primd {

class ConfigFile {
public:
    static ConfigFile read(const std::string& path);

    std::string text(const std::string& key) const;
    std::string text(const std::string& key, const std::string& fallback) const;
    double number(const std::string& key) const;
    long integer(const std::string& key) const;
    std::vector<std::string> all(const std::string& key) const;
    bool has(const std::string& key) const { return values_.count(key) > 0; }
    const std::string& path() const { return path_; }

private:
    std::string path_;
    std::map<std::string, std::vector<std::pair<int, std::string>>> values_;  // key -> (line, value)
};

// The learner's settings from the configuration file: every field of LearnerSettings' table (and its nested
// tables) as "<table>.<name>", spelled out by the controller (primctl::settings_text). Lists may be absent.
primctl::engine::LearnerSettings learner_settings(const ConfigFile& config);
// The marker IK's settings: every field of its table as "ik.<name>" (marker input only).
primctl::kinematics::IkSettings ik_settings(const ConfigFile& config);
// The retargeter's settings: every field of its table as "retarget.<name>" (an engine on a robot only).
primctl::kinematics::RetargetSettings retarget_settings(const ConfigFile& config);

// The settings a learner made from the configuration file runs with (its segmenter's, its tree's, its own), in
// the file's own "<table>.<name> = <value>" form, and for marker input the IK's: what `primd-settings CONFIG`
// prints, for the round-trip test.
// Throws primctl::Error, as primd would, for a setting it refuses.
std::string running_settings_text(const ConfigFile& config);

}  // namespace primd
