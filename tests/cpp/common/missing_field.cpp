// Must NOT compile (ctest SettingsTable.AFieldMissingFromItsTableDoesNotCompile builds it and expects the
// message below): a settings struct that gained a field its table lacks.
#include "primctl/common/settings_table.hpp"

namespace sample {

struct Settings {
    int listed = 1;
    double forgotten = 0.5;  // in the struct, not in the table
};

PRIMCTL_SETTINGS_TABLE(Settings, "sample",
    PRIMCTL_SETTING(listed, {0, 10}, "a field in its table"))

}  // namespace sample

int main() { return static_cast<int>(primctl::setting_names<sample::Settings>().size()); }
