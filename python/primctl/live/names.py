"""The names primd and its controllers agree on: LCM channels (after the session's prefix) and the controller's
commands. This file is their one definition: primd's C++ constants (primd_names.hpp, namespace primd::names)
are generated from it at build time by cpp/primd/names_header.py, so it holds plain string assignments only
(`NAME = "text"`, read without importing it)."""

DEFAULT_PREFIX = "PRIMCTL_"

# Channels, after the prefix (docs/live.md has their types and directions).
MARKERS = "MARKERS"          # marker_frame_t in
JOINTS_IN = "JOINTS_IN"      # joint_frame_t in
JOINTS = "JOINTS"            # joint_frame_t out: the IK solution
ROBOT = "ROBOT"              # joint_frame_t out: the robot's configuration (an engine learning on a robot)
SEGMENT = "SEGMENT"          # segment_event_t out
PRIMITIVE = "PRIMITIVE"      # primitive_event_t out
TRANSITION = "TRANSITION"    # transition_event_t out
RECOGNITION = "RECOGNITION"  # recognition_event_t out: recognized while moving
PREDICTION = "PREDICTION"    # prediction_event_t out: the likeliest next primitives
STATE = "STATE"              # state_t out
STATUS = "STATUS"            # engine_status_t out
COMMAND = "COMMAND"          # command_t in

# Commands (command_t.command).
SHUTDOWN = "shutdown"        # stop after placing the last segment
SNAPSHOT = "snapshot"        # publish the full state
PING = "ping"                # publish a status now
FINISH = "finish"            # end the stream: place the last segments, keep answering
RESEND = "resend"            # argument: the first state sequence number to publish again
