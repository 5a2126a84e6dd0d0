// primd-settings CONFIG: the settings primd's learner would run with from its configuration file
// (primd::running_settings_text), printed in the file's own "<table>.<name> = <value>" form; no LCM.
// tests/py/test_config.py compares them with the TOML file they were written from, so that every field is seen
// to reach the engine unchanged. (A separate program, not a primd option, while primd's main.cpp is reworked.)
#include <cstdio>
#include <exception>

#include "config.hpp"

int main(int argc, char** argv) {
    if (argc != 2) {
        std::fprintf(stderr, "usage: primd-settings CONFIG\n");
        return 2;
    }
    try {
        std::fputs(primd::running_settings_text(primd::ConfigFile::read(argv[1])).c_str(), stdout);
        return 0;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "primd-settings: %s\n", e.what());
        return 2;
    }
}
