// primd-settings CONFIG: the learner's settings as primd reads them from its configuration file
// (primd::learner_settings) and its learner then holds them, printed back in the same "<table>.<name> = <value>"
// form; no LCM. tests/py/test_config.py compares them with the TOML file they were written from, so that every
// field is seen to reach the engine unchanged.
#include <cstdio>
#include <exception>

#include "config.hpp"
#include "primctl/engine/learner.hpp"

int main(int argc, char** argv) {
    if (argc != 2) {
        std::fprintf(stderr, "usage: primd-settings CONFIG\n");
        return 2;
    }
    try {
        const primctl::engine::Learner learner(primd::learner_settings(primd::ConfigFile::read(argv[1])));
        // What the learner's parts run with, not only what it was given.
        primctl::engine::LearnerSettings running = learner.settings();
        running.segmentation = learner.segmenter().settings();
        running.tree = learner.tree().settings();
        std::fputs(primctl::settings_text(running).c_str(), stdout);
        return 0;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "primd-settings: %s\n", e.what());
        return 2;
    }
}
