// primd: the primctl engine as a process on LCM. Subscribes to marker frames (IK first) or joint frames, runs
// segmentation -> primitive tree -> graph, publishes the IK joints, the learning events and a status about once
// a second. Configured by a file the controller writes (primd CONFIG); stops cleanly on SIGINT, SIGTERM, a
// "shutdown" command or (exit_with_parent) when the process that started it is gone, after placing the last
// segment.
//
// Everything between the bus and the learner (checking and decoding packets, sessions, frame numbering,
// counting, the learning thread, state deltas, resending) is the EngineNode (engine_node.hpp); this file binds
// it to LCM and runs the loop.
//
// Two LCM instances: the receiving thread's (subscriptions, joint frames, status) and one the learning thread
// publishes its events and state on. lcm_publish is thread-safe for udpm (lcm_udpm_publish holds the
// provider's transmit_lock while it sends a message's fragments), but one instance would make a joint frame
// wait behind a state snapshot of megabytes being sent; with its own instance (a publish-only udpm instance
// opens no receive socket or thread) it waits for nothing.
#include <lcm/lcm-cpp.hpp>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <string>
#include <vector>

#include <pthread.h>
#include <sched.h>
#include <unistd.h>

#include <cstring>

#include "anomalies.hpp"
#include "config.hpp"
#include "engine_node.hpp"

namespace {

std::atomic<bool> stop_requested{false};
void on_signal(int) { stop_requested = true; }

// The node's messages onto LCM. Each message is encoded into a buffer kept between calls (lcm-cpp's
// publish(channel, message*) allocates one per message) and sent as bytes.
class LcmPublisher final : public primd::Publisher {
public:
    explicit LcmPublisher(lcm::LCM& lcm) : lcm_(lcm) {}
    void publish(const std::string& c, const primctl_msgs::joint_frame_t& m) override { send(c, m); }
    void publish(const std::string& c, const primctl_msgs::segment_event_t& m) override { send(c, m); }
    void publish(const std::string& c, const primctl_msgs::primitive_event_t& m) override { send(c, m); }
    void publish(const std::string& c, const primctl_msgs::transition_event_t& m) override { send(c, m); }
    void publish(const std::string& c, const primctl_msgs::recognition_event_t& m) override { send(c, m); }
    void publish(const std::string& c, const primctl_msgs::prediction_event_t& m) override { send(c, m); }
    void publish(const std::string& c, const primctl_msgs::state_t& m) override { send(c, m); }
    void publish(const std::string& c, const primctl_msgs::engine_status_t& m) override { send(c, m); }

private:
    template <typename Message>
    void send(const std::string& channel, const Message& m) {
        const int size = m.getEncodedSize();
        if (buffer_.size() < static_cast<size_t>(size)) buffer_.resize(static_cast<size_t>(size));
        m.encode(buffer_.data(), 0, size);
        lcm_.publish(channel, buffer_.data(), static_cast<unsigned>(size));
    }
    lcm::LCM& lcm_;
    std::vector<unsigned char> buffer_;
};

// Hands a packet to one of the node's entry points (each runs behind the node's exception barrier: nothing
// unwinds into LCM's C code, which would abort the process).
template <void (primd::EngineNode::*Receive)(const void*, std::size_t)>
struct Handler {
    primd::EngineNode* node;
    void handle(const lcm::ReceiveBuffer* buffer, const std::string&) {
        (node->*Receive)(buffer->data, buffer->data_size);
    }
};

// "true" or "false" (optional setting).
bool flag(const primd::ConfigFile& c, const std::string& key, bool fallback) {
    const std::string v = c.text(key, fallback ? "true" : "false");
    primctl::require(v == "true" || v == "false", key, " = '", v, "' is not true or false");
    return v == "true";
}

}  // namespace

int main(int argc, char** argv) {
    std::string path;
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        if (a == "--help" || a == "-h") {
            std::printf("usage: primd CONFIG\n"
                        "primctl's engine process on LCM: segments, learns and recognises the motion it receives.\n"
                        "CONFIG is the settings file `primctl start` writes before it starts primd (and supervises\n"
                        "it); run the engine with `primctl start` (docs/live.md).\n");
            return 0;
        }
        if (a == "--config" && i + 1 < argc) path = argv[++i];
        else if (path.empty()) path = a;
    }
    if (path.empty()) {
        std::fprintf(stderr, "usage: primd CONFIG\n");
        return 2;
    }
    // The process that started primd (the controller): with exit_with_parent, primd stops when it is gone.
    // getppid() is polled rather than prctl(PR_SET_PDEATHSIG) used, because the death signal comes when the
    // parent *thread* that forked ends, and a Python controller may start primd from a thread that ends long
    // before the controller does.
    const pid_t parent = getppid();
    try {
        const primd::ConfigFile config = primd::ConfigFile::read(path);
        const bool exit_with_parent = flag(config, "exit_with_parent", false);
        const std::string url = config.text("lcm_url", "");
        // Optionally the receiving thread at a real-time priority (SCHED_FIFO), before LCM's receive thread is
        // made (it inherits it) and the learning thread (which goes back to normal scheduling, below it): on a
        // machine busier than its cores, frames then wait for nothing but each other. It blocks in LCM between
        // frames, so it cannot take a core from anyone for longer than a frame's work.
        const long priority = config.has("realtime_priority") ? config.integer("realtime_priority") : 0;
        primctl::require(priority >= 0 && priority <= 99, "realtime_priority = ", priority,
                         " is out of range [0 (off), 99]");
        std::string scheduling;  // for the "running" line
        if (priority > 0) {
            sched_param p{};
            p.sched_priority = static_cast<int>(priority);
            if (const int e = pthread_setschedparam(pthread_self(), SCHED_FIFO, &p))
                std::fprintf(stderr, "primd: cannot run at real-time priority %ld (%s): running without\n", priority,
                             std::strerror(e));
            else
                scheduling = ", real-time priority " + std::to_string(priority);
        }
        lcm::LCM lcm(url);
        lcm::LCM learning_lcm(url);
        if (!lcm.good() || !learning_lcm.good()) {
            std::fprintf(stderr, "primd: cannot open LCM at '%s'\n", url.c_str());
            return 1;
        }
        const primd::EngineNodeSettings settings = primd::node_settings(config);
        // Input messages LCM queues for the receiving thread before it drops them (lcm's default is 30: 8 ms of
        // a 120 Hz stream replayed at 30 times real time; a moment's descheduling on a busy machine lost frames).
        const long input_queue = config.has("lcm.input_queue") ? config.integer("lcm.input_queue") : 2000;
        primctl::require(input_queue >= 1 && input_queue <= 1000000, "lcm.input_queue = ", input_queue,
                         " is out of range [1, 1000000]");
        primd::Anomalies anomalies;
        LcmPublisher realtime(lcm), learning(learning_lcm);
        primd::EngineNode node(settings, realtime, learning, anomalies);
        Handler<&primd::EngineNode::receive_markers> markers{&node};
        Handler<&primd::EngineNode::receive_joints> joints{&node};
        Handler<&primd::EngineNode::receive_command> commands{&node};
        lcm::Subscription* input =
            settings.input == "markers" ? lcm.subscribe(node.channels().markers, &decltype(markers)::handle, &markers)
                                        : lcm.subscribe(node.channels().joints_in, &decltype(joints)::handle, &joints);
        input->setQueueCapacity(static_cast<int>(input_queue));
        lcm.subscribe(node.channels().command, &decltype(commands)::handle, &commands);
        std::signal(SIGINT, on_signal);
        std::signal(SIGTERM, on_signal);
        const std::string robot = settings.robot.name.empty()
                                      ? ""
                                      : ", retargeted to robot " + settings.robot.name + " (" +
                                            std::to_string(settings.robot.learned_joints.size()) + " joints learned)";
        std::fprintf(stderr, "primd: running (input %s%s, LCM '%s'%s%s)\n", settings.input.c_str(), robot.c_str(),
                     url.c_str(), exit_with_parent ? ", exits with its parent" : "", scheduling.c_str());
        using Clock = std::chrono::steady_clock;
        auto last_status = Clock::now();
        const char* reason = "stopped";
        while (!stop_requested && !node.shutdown_requested()) {
            lcm.handleTimeout(100);
            node.poll();
            if (Clock::now() - last_status > std::chrono::seconds(1)) {
                node.publish_status();
                last_status = Clock::now();
            }
            if (exit_with_parent && getppid() != parent) {
                std::fprintf(stderr, "primd: the process that started it (pid %d) is gone: stopping\n", int(parent));
                reason = "parent gone";
                break;
            }
        }
        if (stop_requested) reason = "signal";
        else if (node.shutdown_requested()) reason = "shutdown command";
        try {
            node.finish();
        } catch (const std::exception& e) {
            // The last segment could not be closed: the rest is learned and published; stop as usual.
            std::fprintf(stderr, "primd: finishing the stream failed: %s\n", e.what());
        }
        node.drain();
        node.publish_status("stopped");
        std::fprintf(stderr, "primd: stopped (%s): %s\n", reason, node.summary().c_str());
        return 0;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "primd: %s\n", e.what());
        return 2;
    }
}
