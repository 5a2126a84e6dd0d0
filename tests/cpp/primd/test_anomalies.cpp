// primd's rate-limited anomaly reports and the exception barrier around its handlers.
#include "anomalies.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <new>
#include <string>

#include "barrier.hpp"
#include "primctl/common/error.hpp"

using namespace primd;

namespace {

std::string contents(std::FILE* f) {
    std::fflush(f);
    std::rewind(f);
    std::string out;
    for (int c; (c = std::fgetc(f)) != EOF;) out += static_cast<char>(c);
    return out;
}

int lines(const std::string& s) { return static_cast<int>(std::count(s.begin(), s.end(), '\n')); }

}  // namespace

TEST(Anomalies, TheFirstTenThenOneLinePerThousandWithTheCount) {
    std::FILE* f = std::tmpfile();
    Anomalies a(f);
    for (int i = 0; i < 2500; ++i) a.report("malformed packet", "packet " + std::to_string(i));
    for (int i = 0; i < 3; ++i) a.report("rejected frame", "value " + std::to_string(i));
    const std::string out = contents(f);
    EXPECT_EQ(lines(out), 10 + 2 + 3) << out;
    EXPECT_NE(out.find("primd: malformed packet: packet 0\n"), std::string::npos);
    EXPECT_NE(out.find("primd: malformed packet: 1000 so far, the last: packet 999\n"), std::string::npos) << out;
    EXPECT_NE(out.find("primd: malformed packet: 2000 so far"), std::string::npos);
    EXPECT_EQ(a.count("malformed packet"), 2500);
    EXPECT_EQ(a.summary(), "malformed packet 2500, rejected frame 3");
    std::fclose(f);
}

TEST(Barrier, CatchesEverythingKeepsTheTextAndSaysWhetherTheMessageStillNeedsCounting) {
    std::FILE* f = std::tmpfile();
    Anomalies a(f);
    Barrier b(a, 60);
    EXPECT_EQ(b.run("JOINTS_IN", [] {}), Barrier::Outcome::kDone);
    EXPECT_EQ(b.run("JOINTS_IN", [] { primctl::require(false, "variances must be positive, got ", -1); }),
              Barrier::Outcome::kFailed);
    EXPECT_EQ(b.last_error(), "JOINTS_IN: variances must be positive, got -1");
    EXPECT_EQ(b.run("MARKERS", [] { throw std::bad_alloc(); }), Barrier::Outcome::kFailed);
    EXPECT_EQ(b.run("MARKERS", [] { throw 42; }), Barrier::Outcome::kFailed);
    EXPECT_EQ(b.last_error(), "MARKERS: an exception that is not a std::exception");
    EXPECT_EQ(b.run("COMMAND",
                    [&] {
                        b.mark_counted();
                        throw std::runtime_error(std::string(100, 'x'));
                    }),
              Barrier::Outcome::kFailedAfterCount);
    EXPECT_EQ(b.last_error().size(), 60u);  // kept within the status message's limit
    EXPECT_EQ(b.failures(), 4);
    EXPECT_EQ(a.count("handler error"), 4);
    EXPECT_EQ(b.run("COMMAND", [] {}), Barrier::Outcome::kDone);  // and the next message goes through
    std::fclose(f);
}

// A fuzzed command string reached primd's stderr as raw bytes, which the controller (reading it as UTF-8) and
// the terminal choked on; and last_error travels in the status message, decoded as UTF-8 too.
TEST(Anomalies, WhatAPacketCarriedIsShownAsPrintableAscii) {
    std::FILE* f = std::tmpfile();
    Anomalies a(f);
    a.report("refused command", std::string("unknown command '\xc0\x1b[31m\n\\'"));
    const std::string out = contents(f);
    EXPECT_EQ(out, "primd: refused command: unknown command '\\xc0\\x1b[31m\\x0a\\x5c'\n");
    Barrier barrier(a, 64);
    barrier.run("PRIMCTL_COMMAND", [] { throw primctl::Error(std::string("bad \xff byte")); });
    EXPECT_EQ(barrier.last_error(), "PRIMCTL_COMMAND: bad \\xff byte");
}
