#pragma once
// Where primd's engine node sends its messages, and the channels they go on. main.cpp's Publisher encodes into
// a buffer it keeps and hands the bytes to LCM; tests record the messages.
#include <string>

#include "primctl_msgs/engine_status_t.hpp"
#include "primctl_msgs/joint_frame_t.hpp"
#include "primctl_msgs/prediction_event_t.hpp"
#include "primctl_msgs/primitive_event_t.hpp"
#include "primctl_msgs/recognition_event_t.hpp"
#include "primctl_msgs/segment_event_t.hpp"
#include "primctl_msgs/state_t.hpp"
#include "primctl_msgs/transition_event_t.hpp"

namespace primd {

// One call per message type. A Publisher is used by one thread (the node has one for its receiving thread and
// one for its learning thread).
class Publisher {
public:
    virtual ~Publisher() = default;
    virtual void publish(const std::string& channel, const primctl_msgs::joint_frame_t& message) = 0;
    virtual void publish(const std::string& channel, const primctl_msgs::segment_event_t& message) = 0;
    virtual void publish(const std::string& channel, const primctl_msgs::primitive_event_t& message) = 0;
    virtual void publish(const std::string& channel, const primctl_msgs::transition_event_t& message) = 0;
    virtual void publish(const std::string& channel, const primctl_msgs::recognition_event_t& message) = 0;
    virtual void publish(const std::string& channel, const primctl_msgs::prediction_event_t& message) = 0;
    virtual void publish(const std::string& channel, const primctl_msgs::state_t& message) = 0;
    virtual void publish(const std::string& channel, const primctl_msgs::engine_status_t& message) = 0;
};

// The full channel names of one session: the prefix and the names of python/primctl/live/names.py.
struct Channels {
    explicit Channels(const std::string& prefix);
    std::string markers, joints_in, joints, robot, segment, primitive, transition, recognition, prediction, state,
        status, command;
};

}  // namespace primd
