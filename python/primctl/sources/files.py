"""A motion capture file as an input: joint angles (AMC, BVH), C3D markers, or the virtual markers of a
joint-angle file on a body model. The formats are read by primctl.mocap; this composes them."""

from __future__ import annotations

import os

from primctl.data import CMU
from primctl.kinematics.body import motion_configurations
from primctl.kinematics.virtual import Imperfections, virtual_markers
from primctl.mocap import read_asf, read_motion
from primctl.mocap.c3d_file import read_c3d
from primctl.pipeline.segmentation import ik_channel_names
from primctl.sources.markers import MarkerOptions


class Recording:
    """One input file, as the learner and the replay see it: joint angles (`motion`), or markers (`markers`,
    frames x markers x 3 metres, NaN where occluded, solved on `body` by the IK)."""

    def __init__(self, path, markers: MarkerOptions, asf=None, body=None):
        self.path = os.fspath(path)
        self.markers = None
        self.body = body
        lower = self.path.lower()
        if lower.endswith(".c3d"):
            recording = read_c3d(self.path, self.body.marker_names, markers.labels())
            self.markers, self.frame_rate, self.frames = recording.positions, recording.frame_rate, len(recording)
            self.name = recording.name
            self.channel_names = ik_channel_names(self.body.joint_names)
            return
        motion = read_motion(self.path, skeleton=asf)
        self.name, self.frame_rate, self.frames = motion.name, motion.frame_rate, len(motion)
        if markers.virtual:
            skeleton = motion.skeleton or read_asf(CMU / "86.asf")
            configurations = motion_configurations(motion, self.body, skeleton)
            stream = virtual_markers(self.body, configurations, motion.frame_rate,
                                     Imperfections(noise_mm=markers.noise_mm, dropout=markers.dropout,
                                                   occlusion_frames=markers.occlusion_frames, seed=markers.seed))
            self.markers = stream.positions
            self.channel_names = ik_channel_names(self.body.joint_names)
        else:
            self.motion = motion
            self.channel_names = list(motion.channel_names)
        self.root_joint = getattr(motion, "root_joint", "root")
