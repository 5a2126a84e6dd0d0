"""Recording the bus to MCAP (`primctl record`) for Foxglove and for primctl; primctl.sources.logs reads the
recordings back.

The layout (docs/live.md, "MCAP and Foxglove"), written by foxglove-sdk through live/foxglove_bridge.py:
- every LCM channel once, raw (message encoding `lcm`, schema `primctl_msgs.<type>` with the type's .lcm
  definition): what a replay publishes again byte for byte and what `start --source x.mcap` reads;
- /tf (foxglove.FrameTransforms: every link of the body, from the joint frames through the core's forward
  kinematics), /robot_description (the URDF, std_msgs/String layout), /markers (foxglove.SceneUpdate spheres),
  /events (foxglove.Log: the console's notices), /primctl/<event> (JSON, enums as strings);
- the URDF also as the attachment robot.urdf and in the metadata record "robot_description".
One clock: log times, publish times and the Foxglove messages' timestamps are the receive time in nanoseconds
since the Unix epoch.
"""

from __future__ import annotations

import foxglove

from primctl.live.foxglove_bridge import FoxgloveBridge
from primctl.live.names import DEFAULT_PREFIX

URDF_ATTACHMENT = "robot.urdf"
URDF_METADATA = "robot_description"


class McapRecorder:
    """Subscribes to every channel of a bus and writes what arrives to an MCAP file until closed; the body
    (kinematics.body.Body) is the model the joint frames are posed on; with `robot`, the robot's configurations
    (ROBOT) are posed on it instead; `lab_to_model` (a rotation (3, 3)) turns a lab's markers streamed in its own
    axes into the body's frame."""

    def __init__(self, bus, path, body, prefix: str = DEFAULT_PREFIX, robot=None, lab_to_model=None):
        self.context = foxglove.Context()
        self.writer = foxglove.open_mcap(str(path), allow_overwrite=True, context=self.context,
                                         writer_options=foxglove.mcap.MCAPWriteOptions(profile=""))
        self.bridge = FoxgloveBridge(bus, self.context, body, prefix, robot=robot, lab_to_model=lab_to_model)
        started = self.bridge.started_ns
        urdf, source = self.bridge.urdf, body.source if robot is None else robot.urdf_path
        self.writer.attach(log_time=started, create_time=started, name=URDF_ATTACHMENT,
                           media_type="application/xml", data=urdf.encode())
        self.writer.write_metadata(URDF_METADATA, {"urdf": urdf, "source": source})

    @property
    def missing_meshes(self) -> list[str]:
        return self.bridge.missing_meshes

    @property
    def count(self) -> int:
        return self.bridge.count

    @property
    def raw_channels(self) -> dict:
        return self.bridge.raw

    @property
    def unconverted(self) -> int:
        return self.bridge.unconverted

    @property
    def unposed(self) -> int:
        """Joint frames recorded raw only: their joints are not the body's (no transforms)."""
        return self.bridge.unposed

    @property
    def lost_segments(self) -> list[tuple[int, int, int]]:
        """(session, first, last) of each hole in a session's segment numbering (events lost on the bus)."""
        return self.bridge.lost_segments

    def close(self) -> None:
        self.bridge.close()  # (every message waiting for conversion is written first)
        with self.bridge.lock:
            self.writer.close()
