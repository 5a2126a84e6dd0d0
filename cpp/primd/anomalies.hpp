#pragma once
// primd's stderr for things that go wrong with its input: one line per anomaly class for the first few, then
// one line per `every` with the count, so that a fuzzed or misconfigured bus cannot flood the log (thousands of
// packets a second) and a real problem is still seen with what it said. Output goes to a FILE* (stderr in
// primd, a temporary file in tests).
#include <cstdint>
#include <cstdio>
#include <map>
#include <string>

namespace primd {

// `text` with every byte outside printable ASCII as \xNN: what a packet carried (a command string, a name) is
// shown in a terminal and decoded as UTF-8 by the controller, and must be neither raw bytes nor escapes.
std::string printable(const std::string& text);

class Anomalies {
public:
    explicit Anomalies(std::FILE* out = stderr, std::int64_t first = 10, std::int64_t every = 1000)
        : out_(out), first_(first), every_(every) {}

    // Counts one anomaly of `kind` ("malformed packet", "handler error", ...) and prints it when due.
    // Returns true when it printed.
    bool report(const std::string& kind, const std::string& what);

    std::int64_t count(const std::string& kind) const;
    std::FILE* out() const { return out_; }
    // "kind: n, kind: n" for the exit summary ("none" when nothing happened).
    std::string summary() const;

private:
    std::FILE* out_;
    std::int64_t first_, every_;
    std::map<std::string, std::int64_t> counts_;
};

}  // namespace primd
