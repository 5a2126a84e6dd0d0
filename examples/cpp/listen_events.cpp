// What a robot's C++ program hears from primctl's engine on LCM: the segments it cuts, the primitives it forms
// and recognizes (while the motion goes on and when it ends) and the likeliest next ones. The C++ twin of
// examples/listen_events.py: the message types are lcm-gen's C++ of lcmtypes/*.lcm, as a lab's own build makes
// them (`lcm-gen --cpp --cpp-std=c++11 --python --java lcmtypes/*.lcm`), linked with LCM alone (no primctl code).
//
//     listen_events [URL] [SECONDS]      (URL "" or left out: LCM's default; SECONDS: stop after that long)
//
// One line per event until SIGINT, SIGTERM or SECONDS, then the counts.
#include <lcm/lcm-cpp.hpp>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "primctl_msgs/prediction_event_t.hpp"
#include "primctl_msgs/primitive_event_t.hpp"
#include "primctl_msgs/recognition_event_t.hpp"
#include "primctl_msgs/segment_event_t.hpp"

namespace {

volatile std::sig_atomic_t stopping = 0;

struct Listener {
    int segments = 0, formed = 0, recognized = 0, recognizing = 0, predictions = 0;

    void segment(const lcm::ReceiveBuffer*, const std::string&, const primctl_msgs::segment_event_t* m) {
        ++segments;
        std::printf("segment %lld: frames %lld-%lld -> %s%s\n", static_cast<long long>(m->segment),
                    static_cast<long long>(m->start_frame), static_cast<long long>(m->end_frame),
                    m->node != 0 ? ("primitive " + std::to_string(m->node)).c_str() : "no primitive yet",
                    m->recognized ? " (recognized)" : "");
        std::fflush(stdout);
    }
    void primitive(const lcm::ReceiveBuffer*, const std::string&, const primctl_msgs::primitive_event_t* m) {
        const bool is_new = m->kind == primctl_msgs::primitive_event_t::FORMED;
        ++(is_new ? formed : recognized);
        std::printf("%s %d\n", is_new ? "new primitive" : "recognized", m->node);
        std::fflush(stdout);
    }
    void recognition(const lcm::ReceiveBuffer*, const std::string&, const primctl_msgs::recognition_event_t* m) {
        ++recognizing;
        std::printf("recognizing %d (%.2f) at frame %lld\n", m->node, m->probability,
                    static_cast<long long>(m->frame));
        std::fflush(stdout);
    }
    void prediction(const lcm::ReceiveBuffer*, const std::string&, const primctl_msgs::prediction_event_t* m) {
        ++predictions;
        std::printf("next after primitive %d:", m->from_node);
        for (int k = 0; k < m->num_next; ++k) std::printf(" %d (%.2f)", m->next_nodes[k], m->probabilities[k]);
        std::printf("\n");
        std::fflush(stdout);
    }
};

}  // namespace

int main(int argc, char** argv) {
    const std::string url = argc > 1 ? argv[1] : "";
    double seconds = 0.0;  // (0: until a signal)
    if (argc > 2) {
        char* end = nullptr;
        seconds = std::strtod(argv[2], &end);
        if (end == argv[2] || *end != '\0' || !(seconds > 0.0)) {  // (also NaN)
            std::fprintf(stderr, "usage: listen_events [URL] [SECONDS]: SECONDS is more than 0, got '%s'\n",
                         argv[2]);
            return 2;
        }
    }
    if (argc > 3) {
        std::fprintf(stderr, "usage: listen_events [URL] [SECONDS]\n");
        return 2;
    }
    lcm::LCM bus(url);
    if (!bus.good()) {
        std::fprintf(stderr, "listen_events: cannot open LCM at '%s'\n", url.c_str());
        return 1;
    }
    Listener listener;
    bus.subscribe("PRIMCTL_SEGMENT", &Listener::segment, &listener);
    bus.subscribe("PRIMCTL_PRIMITIVE", &Listener::primitive, &listener);
    bus.subscribe("PRIMCTL_RECOGNITION", &Listener::recognition, &listener);
    bus.subscribe("PRIMCTL_PREDICTION", &Listener::prediction, &listener);
    std::signal(SIGINT, [](int) { stopping = 1; });
    std::signal(SIGTERM, [](int) { stopping = 1; });
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (!stopping && (seconds <= 0 || std::chrono::steady_clock::now() < end)) bus.handleTimeout(100);
    std::printf("heard %d segments, %d formed, %d recognized, %d recognizing, %d predictions\n", listener.segments,
                listener.formed, listener.recognized, listener.recognizing, listener.predictions);
    return 0;
}
