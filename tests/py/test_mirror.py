"""A motion's mirror image (left and right exchanged) recognized as the primitive of the motion (tree.mirror = 1,
the default):
the map of CMU's bones that the tree is given, checked against the skeleton's own kinematics, and a recording's
mirror image learned after it, offline and in the engine's settings."""

from __future__ import annotations

import dataclasses

import numpy as np

from primctl import data
from primctl.config import config_from_dict
from primctl.kinematics.body import body_from_skeleton, forward, motion_configurations
from primctl.live.controller import engine_settings
from primctl.mocap import read_motion
from primctl.pipeline.learning import LearningRun
from primctl.pipeline.segmentation import mirror_map
from primctl.sources import open_source

SKELETON = data.recording("86_01").with_name("86.asf")  # (subject 13's trials are read with it, as the demo does)


def _mirrored(motion, of, sign):
    """The motion's mirror image by a map of its own channels (the root's left as it is)."""
    frames = motion.frames.copy()
    for k, (to, s) in enumerate(zip(of, sign)):
        frames[:, to] = s * motion.frames[:, k]
    return dataclasses.replace(motion, frames=frames)


def _channel_map(names):
    """mirror_map over all of a recording's channels, the root's kept as they are."""
    body = [n for n in names if not n.startswith("root.")]
    of, sign = mirror_map(body)
    index = {n: k for k, n in enumerate(names)}
    full_of, full_sign = list(range(len(names))), [1.0] * len(names)
    for k, name in enumerate(body):
        full_of[index[name]], full_sign[index[name]] = index[body[of[k]]], sign[k]
    return full_of, full_sign


def test_the_map_exchanges_the_sides_keeping_flexion_and_turning_the_other_rotations():
    names = ["lowerback.rx", "lowerback.ry", "lfemur.rx", "lfemur.rz", "rfemur.rx", "rfemur.rz", "ltibia.rx",
             "rtibia.rx"]
    of, sign = mirror_map(names)
    assert [names[k] for k in of] == ["lowerback.rx", "lowerback.ry", "rfemur.rx", "rfemur.rz", "lfemur.rx",
                                      "lfemur.rz", "rtibia.rx", "ltibia.rx"]
    assert sign == [1, -1, 1, -1, 1, -1, 1, 1]
    # An AMC read without its ASF numbers the dofs: they are CMU's (the shipped skeleton's: femur rx ry rz).
    assert mirror_map(["lfemur.0", "lfemur.1", "rfemur.0", "rfemur.1"]) == ([2, 3, 0, 1], [1, -1, 1, -1])
    # Not CMU's bones, a side without its partner, a dof the bone does not have: no map.
    assert mirror_map(["LeftUpLeg.rx", "RightUpLeg.rx"]) is None
    assert mirror_map(["lfemur.rx", "lowerback.rx"]) is None
    assert mirror_map(["ltibia.1", "rtibia.1"]) is None


def test_the_mirrored_angles_put_the_skeleton_in_its_mirror_image():
    """The map's signs by the skeleton's kinematics: the bones of the mirrored pose lie where the pose's bones lie
    reflected across the body's sagittal plane (x, the root turned to 0), within what the subject's left and right
    bones differ by (median over the frames); a map without the signs (every angle moved as it is) puts them tens
    of centimetres off."""
    motion = read_motion(data.recording("13_29"), skeleton=SKELETON)
    motion = dataclasses.replace(motion, frames=motion.frames[2800:3300:10].copy())
    root = [k for k, n in enumerate(motion.channel_names) if n.startswith("root.")]
    motion.frames[:, root] = 0.0
    of, sign = _channel_map(list(motion.channel_names))
    body = body_from_skeleton(motion.skeleton)
    links = list(body.model.link_names)

    def off_by(signs):
        pose = forward(body, motion_configurations(motion, body, motion.skeleton))[0][:, :, :3, 3]
        image = _mirrored(motion, of, signs)
        mirrored = forward(body, motion_configurations(image, body, motion.skeleton))[0][:, :, :3, 3]
        errors = []
        for bone in ("lfemur", "ltibia", "lfoot", "lhumerus", "lradius", "lwrist", "head"):
            partner = "r" + bone[1:] if bone != "head" else bone
            reflected = pose[:, links.index(bone)] * np.array([-1.0, 1.0, 1.0])
            errors.append(np.median(np.linalg.norm(mirrored[:, links.index(partner)] - reflected, axis=1)))
        return max(errors)

    assert off_by(sign) < 0.06
    assert off_by([1.0] * len(sign)) > 0.15


def _learned_with_its_image(mirror: int):
    """The recording's segments learned, then those of its mirror image: how many of the image's are recognized."""
    motion = read_motion(data.recording("13_29"), skeleton=SKELETON)
    motion = dataclasses.replace(motion, frames=motion.frames[2700:3900].copy())  # knee raises and squats
    config = config_from_dict({"tree": {"mirror": mirror}}, "test")
    run = LearningRun(config)
    run.learn(motion, "13_29")
    first = len(run.segments)
    run.learn(_mirrored(motion, *_channel_map(list(motion.channel_names))), "13_29 mirrored")
    image = run.segments[first:]
    return sum(s.recognized for s in image), len(image), run


def test_a_recordings_mirror_image_is_recognized_as_its_primitives_with_the_mirror():
    with_mirror, count, run = _learned_with_its_image(1)
    without, count_without, _ = _learned_with_its_image(0)
    assert count >= 4 and count_without >= 4
    assert with_mirror >= count - 1, f"{with_mirror} of {count} recognized"
    assert without < with_mirror
    assert len(run.tree.settings.mirror_of) == run.tree.dimension  # the tree was given the map


def test_the_live_engine_is_given_the_map_of_the_channels_it_learns():
    recording = open_source(data.recording("86_01"), bus=False)
    settings, kind, _ = engine_settings(recording, config_from_dict({"tree": {"mirror": 1}}, "test"))
    assert kind == "joints"
    kept = [recording.channel_names[k] for k in settings.segmentation.channels]
    assert [kept[k] for k in settings.tree.mirror_of][:3] == [kept[0], kept[1], kept[2]]  # lowerback: itself
    assert kept[settings.tree.mirror_of[kept.index("lfemur.rx")]] == "rfemur.rx"
    off, _, _ = engine_settings(recording, config_from_dict({"tree": {"mirror": 0}}, "test"))
    assert list(off.tree.mirror_of) == []
    default, _, _ = engine_settings(recording, config_from_dict({}, "test"))
    assert list(default.tree.mirror_of) == list(settings.tree.mirror_of)  # (on by default)
