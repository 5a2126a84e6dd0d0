"""A BVH file's own skeleton as the body its poses are drawn, recorded and shown live on (kinematics/bvh_urdf.py)."""

import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import run_primctl, start_with_a_page, written_z_up
from primctl.kinematics.asf_bvh import asf_hierarchy, asf_motion_as_bvh
from primctl.kinematics.body import MODELS, body_from_bvh, body_from_skeleton, bvh_motion_configurations, \
    forward, motion_configurations
from primctl.kinematics.bvh_urdf import hierarchy_to_urdf, length_unit
from primctl.kinematics.rotations import quaternion_rotation
from primctl.mocap import read_amc, read_asf, read_bvh
from primctl.mocap.bvh import write_bvh
from primctl.view.poses import JointFramePoser, drawn_body, recording_pose

# A small skeleton in centimetres: hips 90 cm up, a leg, a spine with an arm held out to the left and a head.
FIGURE = """HIERARCHY
ROOT Hips
{
  OFFSET 0 90 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT LeftUpLeg
  {
    OFFSET 10 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT LeftLeg
    {
      OFFSET 0 -45 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 -45 0
      }
    }
  }
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT LeftArm
    {
      OFFSET 15 40 0
      CHANNELS 3 Xrotation Yrotation Zrotation
      End Site
      {
        OFFSET 30 0 0
      }
    }
    JOINT Head
    {
      OFFSET 0 50 0
      End Site
      {
        OFFSET 0 20 0
      }
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.0083333
0 90 0 0 0 0  0 0 0  0 0 0  0 0 0  0 0 0
5 90 0 0 0 90  0 0 0  0 0 0  0 0 0  0 90 0
0 90 0 0 0 0  0 0 0  0 0 0  0 0 0  90 0 90
"""


def _figure(tmp_path):
    path = tmp_path / "figure.bvh"
    path.write_text(FIGURE)
    return path


def _place(body, frames, link):
    return frames[:, list(body.model.link_names).index(link), :3, 3]


def test_a_bvh_skeleton_is_posed_as_its_channels_turn_it(tmp_path):
    motion = read_bvh(_figure(tmp_path))
    assert length_unit(motion.hierarchy) == ("cm", 0.01)  # 1.8 m tall in centimetres, not 1.8 cm or 180 m
    body = body_from_bvh(motion.hierarchy)
    assert [j for j in body.joint_names if j.startswith("LeftArm")] == ["LeftArm_rx", "LeftArm_ry", "LeftArm_rz"]
    frames = forward(body, bvh_motion_configurations(motion, body))[0]
    # At rest: where the offsets put every joint, in metres.
    assert np.allclose(_place(body, frames, "Head_end")[0], [0, 1.7, 0])
    assert np.allclose(_place(body, frames, "LeftArm_end")[0], [0.45, 1.4, 0])
    assert np.allclose(_place(body, frames, "LeftLeg_end")[0], [0.1, 0, 0])
    # Frame 1: the body 5 cm along x, turned a quarter about y (x goes to -z), the arm a quarter more about its y.
    assert np.allclose(_place(body, frames, "Hips")[1], [0.05, 0.9, 0])
    assert np.allclose(_place(body, frames, "LeftArm")[1], [0.05, 1.4, -0.15])
    assert np.allclose(_place(body, frames, "LeftArm_end")[1], [0.05 - 0.3, 1.4, -0.15])
    # Frame 2: the arm's channels in its own order, X then Z (R = Rx Ry Rz): about z the arm points up, then x
    # turns that up towards +z. Applied the other way round (Rz Rx) it would point up, not forward.
    assert np.allclose(_place(body, frames, "LeftArm_end")[2], [0.15, 1.4, 0.3])


def test_a_bvh_made_from_an_amc_poses_every_joint_where_the_asf_body_does(tmp_path, cmu):
    """86_01's first frames written as BVH (kinematics/asf_bvh.py: each bone's motion in world-aligned axes,
    C_b R_b C_b^-1, its offset the parent bone's vector, centimetres) and posed on the BVH's own skeleton: every
    bone starts where the ASF model of subject 86 puts it."""
    skeleton = read_asf(cmu / "86.asf")
    amc = read_amc(cmu / "86_01.amc.gz", skeleton=skeleton)
    frames = amc.frames[:40:8]
    path = tmp_path / "86_01.bvh"
    _bvh_of(skeleton, amc.channel_names, frames, path)
    motion = read_bvh(path)
    assert length_unit(motion.hierarchy)[0] == "cm"
    bvh_body = body_from_bvh(motion.hierarchy)
    ours = forward(bvh_body, bvh_motion_configurations(motion, bvh_body))[0]
    asf_body = body_from_skeleton(skeleton, excluded_bones=())
    amc.frames = frames
    theirs = forward(asf_body, motion_configurations(amc, asf_body, skeleton))[0]
    for bone in skeleton.bones:
        assert np.abs(_place(bvh_body, ours, bone) - _place(asf_body, theirs, bone)).max() < 1e-6, bone


def _bvh_of(skeleton, channel_names, frames, path) -> None:
    hierarchy = asf_hierarchy(skeleton)
    write_bvh(path, hierarchy, *asf_motion_as_bvh(skeleton, hierarchy, channel_names, frames), 120.0)


def test_show_pose_draws_a_bvh_frame_on_its_own_skeleton(tmp_path):
    figure = _figure(tmp_path)
    poses = recording_pose(f"{figure}@1")
    assert poses.body.hierarchy is not None and poses.link_frames.shape[0] == 1
    assert np.allclose(_place(poses.body, poses.link_frames, "LeftArm")[0], [0.05, 1.4, -0.15])
    result = run_primctl("show", "pose", f"{figure}@1", "-o", tmp_path / "pose.png")
    assert (tmp_path / "pose.png").stat().st_size > 1000, result.stderr
    refused = run_primctl("show", "pose", f"{figure}@1", "--model", Path(MODELS) / "cmu86.urdf", "-o",
                          tmp_path / "p.png", check=False)
    assert refused.returncode == 2 and "drawn on its own skeleton" in refused.stderr
    beyond = run_primctl("show", "pose", f"{figure}@3", "-o", tmp_path / "p.png", check=False)
    assert beyond.returncode == 2 and "has 3 frames (0..2), asked for frame 3" in beyond.stderr


def test_live_joint_frames_of_a_bvh_are_posed_on_its_skeleton_as_offline(tmp_path):
    """The live view and Foxglove pose a BVH session's joint frames (radians, the file's channel names) on the
    file's skeleton: the same limbs as the offline pose, stood on the floor."""
    from primctl.sources import MarkerOptions, Recording

    figure = _figure(tmp_path)
    recording = Recording(figure, MarkerOptions())
    body = drawn_body(recording)
    assert body.hierarchy is not None
    poser = JointFramePoser(body)
    row = np.deg2rad(recording.motion.frames[1])
    live = poser.link_frames(recording.channel_names, row)
    offline = recording_pose(f"{figure}@1").link_frames[0]
    hips = list(body.model.link_names).index("Hips")
    for link in range(len(live)):  # relative to the hips: the live pose stands where the floor puts it
        assert np.allclose(live[link, :3, 3] - live[hips, :3, 3], offline[link, :3, 3] - offline[hips, :3, 3])
    assert np.allclose(live[:, :3, :3], offline[:, :3, :3])
    assert live[:, 1, 3].min() == pytest.approx(0.02, abs=1e-9)  # its lowest point on the floor


def test_model_from_bvh_writes_a_urdf_check_urdf_accepts(tmp_path):
    figure = _figure(tmp_path)
    urdf = tmp_path / "figure.urdf"
    result = run_primctl("model", "from-bvh", figure, "-o", urdf)
    assert "12 joints + a 6-DoF floating base" in result.stderr and "centimetres" in result.stderr
    assert urdf.read_text() == hierarchy_to_urdf(read_bvh(figure).hierarchy)
    check = subprocess.run(["check_urdf", str(urdf)], capture_output=True, text=True)
    assert check.returncode == 0 and "Successfully Parsed XML" in check.stdout


def test_a_knowledge_base_learned_from_bvh_draws_its_primitives_on_the_file_s_skeleton(tmp_path, cmu):
    """show primitive drew a BVH knowledge base's primitives on the CMU body, whose joints the BVH's channels do not
    turn as they turn the file's skeleton (a BVH of CMU's bones was drawn with its arms thrown about): now on the
    skeleton of the BVH file it learned from."""
    from primctl.kb.generation import knowledge_base_body
    from primctl.view.poses import primitive_poses

    skeleton = read_asf(cmu / "86.asf")
    amc = read_amc(cmu / "86_01.amc.gz", skeleton=skeleton)
    recording = tmp_path / "walk.bvh"
    _bvh_of(skeleton, amc.channel_names, amc.frames[:1800], recording)
    kb = tmp_path / "kb.sqlite"
    run_primctl("learn", recording, "--kb", kb, cwd=tmp_path)
    body = knowledge_base_body(kb)
    assert body is not None and body.source == str(recording)
    leaf = _leaves(kb)[0]
    poses = primitive_poses(kb, leaf, body)
    assert poses.body is body
    # Generated from the BVH's own channels on its own skeleton: the limbs keep their lengths and the feet stay
    # below the head in every frame (on the CMU body these channels put the arms over the head).
    frames = poses.link_frames
    links = list(body.model.link_names)
    head, feet = frames[:, links.index("head"), 1, 3], frames[:, [links.index("lfoot"), links.index("rfoot")], 1, 3]
    assert (head > feet.max(axis=1) + 1.0).all()
    result = run_primctl("show", "primitive", leaf, "--kb", kb, "-o", tmp_path / "p.png", cwd=tmp_path)
    assert (tmp_path / "p.png").stat().st_size > 1000, result.stderr
    (recording).rename(tmp_path / "moved.bvh")  # the recording gone: the run's body model, as before
    assert knowledge_base_body(kb) is None


def test_bvh_angles_that_wrap_at_half_a_turn_are_read_as_the_turn_they_are(tmp_path):
    """Exporters write each rotation channel within [-180, 180]: a body turning through 180 degrees jumped from 179
    to -179 between two frames, a turn of 358 degrees to the segmentation and the HMMs, and a primitive generated
    from such a segment (its root carried from the recording, resampled) was drawn upside down in the frames in
    between. The channels are read unwrapped: continuous, the same rotations."""
    path = tmp_path / "turn.bvh"
    turning = [170.0, 176.0, -178.0, -172.0, 178.0]  # 170 -> 188 -> 182 (back through 180)
    path.write_text(FIGURE.replace("Frames: 3", f"Frames: {len(turning)}").split("MOTION")[0] + "MOTION\n"
                    f"Frames: {len(turning)}\nFrame Time: 0.0083333\n"
                    + "".join(f"0 90 0 0 0 {y:g}  0 0 0  0 0 0  0 0 0  -179 0 179\n" for y in turning))
    motion = read_bvh(path)
    heading = motion.frames[:, motion.channel_names.index("Hips.ry")]
    assert np.allclose(heading, [170, 176, 182, 188, 178])
    assert np.allclose(motion.frames[:, motion.channel_names.index("LeftArm.rx")], -179)  # no jump: as written
    body = body_from_bvh(motion.hierarchy)
    frames = forward(body, bvh_motion_configurations(motion, body))[0]
    written = [np.deg2rad(y) for y in turning]
    expected = np.stack([[[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]] for a in written])
    assert np.allclose(frames[:, list(body.model.link_names).index("Hips"), :3, :3], expected)


def _leaves(kb):
    from primctl.kb.store import open_knowledge_base

    store = open_knowledge_base(kb)
    try:
        return store.primitives_and_groups()[0]
    finally:
        store.close()


def test_a_bvh_session_s_joint_frames_are_recorded_for_foxglove_on_the_file_s_skeleton(tmp_path):
    """`record --model FILE.bvh` (and start's Foxglove server on a BVH source) pose the joint frames on the file's
    skeleton: a transform of every link in every frame, and the skeleton's URDF attached for Foxglove's 3D panel.
    On the CMU body none of the frames' joints were the body's and they were recorded raw only."""
    import primctl_msgs
    from test_foxglove import TRANSFORMS, FakeBus, read_all

    from primctl.live.recorder import McapRecorder
    from primctl.sources import MarkerOptions, Recording

    recording = Recording(_figure(tmp_path), MarkerOptions())
    body = drawn_body(recording)
    path, bus = tmp_path / "figure.mcap", FakeBus()
    recorder = McapRecorder(bus, path, body)
    for frame, row in enumerate(recording.motion.frames):
        m = primctl_msgs.joint_frame_t()
        m.utime, m.session, m.frame = 1_000_000 + frame * 8333, 3, frame
        m.num_joints, m.names, m.positions = len(row), list(recording.channel_names), list(np.deg2rad(row))
        bus.publish("PRIMCTL_JOINTS", m.encode())
    recorder.close()
    _, _, decoded, attachments, _ = read_all(path)
    assert recorder.unposed == 0 and len(decoded[TRANSFORMS]) == recording.frames
    assert any(a.data.decode() == body.urdf for a in attachments)
    # The arm of frame 1, turned a quarter about y with the body: its transform from the spine as offline.
    offline = recording_pose(f"{recording.path}@1").link_frames[0]
    links = list(body.model.link_names)
    arm = np.linalg.solve(offline[links.index("Spine")], offline[links.index("LeftArm")])
    sent = {t.child_frame_id: t for t in decoded[TRANSFORMS][1][1].transforms}
    relative, link = np.eye(4), "LeftArm"
    while link != "Spine":  # the recorded transforms composed from the arm up to the spine
        t = sent[link]
        q = t.rotation
        step = np.eye(4)
        step[:3, :3] = quaternion_rotation([q.w, q.x, q.y, q.z])
        step[:3, 3] = [t.translation.x, t.translation.y, t.translation.z]
        relative, link = step @ relative, t.parent_frame_id
    assert np.allclose(relative, arm, atol=1e-9)
    assert np.allclose(arm[:3, :3], [[0, 0, 1], [0, 1, 0], [-1, 0, 0]], atol=1e-9)  # a quarter about y


def test_start_on_a_bvh_draws_its_joint_frames_on_the_file_s_skeleton(tmp_path, cmu):
    """The live view of `start --source FILE.bvh` posed the joint frames on the CMU body, whose joints they do not
    name ("the skeleton view cannot pose the joint frames", nothing drawn): now on the file's skeleton."""
    import os
    import shutil

    from primctl.live.netns import TEST_URL

    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    recording = tmp_path / "figure.bvh"
    rows = "".join(f"0 90 0 0 0 {3 * k % 360 - 180}  0 0 {k % 40}  0 0 0  0 0 0  {k % 90} 0 0\n" for k in range(360))
    recording.write_text(FIGURE.split("MOTION")[0] + f"MOTION\nFrames: 360\nFrame Time: 0.0083333\n{rows}")
    result = start_with_a_page(tmp_path, ["--source", recording, "--speed", "2", "--url", TEST_URL, "--quiet"])
    assert result.returncode == 0, result.stdout + result.stderr
    assert "cannot pose" not in result.stdout + result.stderr
    drew = [line for line in result.stdout.splitlines() if line.startswith("live view: drew")]
    drawn = int(drew[0].split("drew ")[1].split(" of ")[0])
    assert drawn >= 1, drew


def test_record_model_bvh_attaches_the_file_s_skeleton(tmp_path):
    from test_foxglove import read_all

    figure = _figure(tmp_path)
    out = tmp_path / "figure.mcap"
    run_primctl("record", "-o", out, "--model", figure, "--url", "memq://", "--duration", "0.2")
    attachments = read_all(out)[3]
    assert [a.data.decode() for a in attachments] == [hierarchy_to_urdf(read_bvh(figure).hierarchy)]


def test_generate_writes_a_primitive_as_bvh_posed_as_on_the_asf_body(tmp_path, cmu):
    """`generate -o X.bvh` of a knowledge base learned from AMC recordings (13_29: numbered channels, read on
    subject 86's skeleton): a BVH file (for Blender, MotionBuilder) whose every bone, posed on its own skeleton,
    is where the generated motion puts it on the ASF model."""
    from primctl.kb.generation import generate_primitive
    from primctl.kinematics.asf_bvh import dof_named
    from primctl.kinematics.body import channel_configurations

    kb = tmp_path / "kb.sqlite"
    run_primctl("learn", cmu / "13_29.amc.gz", "--kb", kb)
    leaf = _leaves(kb)[0]
    result = run_primctl("generate", "--kb", kb, "--primitive", leaf, "-o", tmp_path / "p.bvh")
    assert "86.asf (its bones' rotations in BVH's axes, centimetres)" in result.stderr
    motion = read_bvh(tmp_path / "p.bvh")
    body = body_from_bvh(motion.hierarchy)
    ours = forward(body, bvh_motion_configurations(motion, body))[0]
    generated = generate_primitive(kb, leaf)
    skeleton = read_asf(cmu / "86.asf")
    asf_body = body_from_skeleton(skeleton, excluded_bones=())
    names = [dof_named(n, skeleton) for n in generated.channels]
    theirs = forward(asf_body, channel_configurations(names, np.deg2rad(generated.degrees()), asf_body, skeleton))[0]
    assert len(ours) == len(theirs) == len(generated.frames)
    root_ours, root_theirs = _place(body, ours, "root"), _place(asf_body, theirs, "root")
    for bone in skeleton.bones:  # (the ASF model's base stays at its rest place: compared from the root)
        assert np.abs((_place(body, ours, bone) - root_ours) - (_place(asf_body, theirs, bone) - root_theirs)).max() \
            < 1e-4, bone
    refused = run_primctl("generate", "--kb", kb, "--primitive", leaf, "-o", tmp_path / "p.json", check=False)
    assert refused.returncode == 2 and "written as CSV or BVH" in refused.stderr


def test_ik_writes_a_capture_s_fit_as_bvh_with_the_subject_s_bone_lengths(tmp_path):
    """`ik TAKE.c3d --subject S -o fit.bvh`: the fit on subject 86's skeleton with the calibrated subject's bone
    lengths, as BVH; posed on its own skeleton, every bone is where the IK's body model puts it."""
    from primctl import data
    from primctl.kinematics.fitting import solve_markers
    from primctl.kinematics.subject import load_subject
    from primctl.sources import MarkerOptions, Recording

    take = data.capture("cmu_135_02")
    run_primctl("calibrate", take, "--frames", "0:240", "-o", tmp_path / "S")
    result = run_primctl("ik", take, "--subject", tmp_path / "S", "--report", tmp_path / "r.json", "-o",
                         tmp_path / "fit.bvh")
    assert "86.asf with the subject's bone lengths" in result.stderr
    motion = read_bvh(tmp_path / "fit.bvh")
    body = body_from_bvh(motion.hierarchy)
    ours = forward(body, bvh_motion_configurations(motion, body))[0]
    subject = load_subject(tmp_path / "S")
    recording = Recording(take, MarkerOptions(subject=str(tmp_path / "S")))
    solved = solve_markers(subject, recording.markers)
    from primctl.kinematics.body import Configurations

    theirs = forward(subject, Configurations(solved["base_positions"], solved["base_rotations"], solved["joints"]))[0]
    assert len(ours) == len(theirs) == recording.frames
    for bone in ("lfemur", "rtibia", "lhumerus", "rradius", "head", "lfoot"):
        assert np.abs(_place(body, ours, bone) - _place(subject, theirs, bone)).max() < 1e-4, bone


def test_a_z_up_bvh_is_drawn_standing_as_its_y_up_twin(tmp_path):
    # A BVH file written Z up was posed in its own axes in the model's Y-up frame: drawn lying on the floor, said
    # to be "0.15 m tall" by model from-bvh, with nothing said. Its skeleton at rest is tallest along z where y is
    # flat: it is turned upright, each joint where its Y-up twin puts it.
    y_up = _figure(tmp_path)
    z_up = tmp_path / "figure_z.bvh"
    z_up.write_text(written_z_up(FIGURE))
    twin, motion = read_bvh(y_up), read_bvh(z_up)
    # (LeftArm: written 40 cm up along z, read stood up as its twin has it, 40 cm up along y)
    assert motion.hierarchy.stood_up_from == "z" and twin.hierarchy.stood_up_from is None
    assert np.allclose(motion.hierarchy.joints[4].offset, [15, 40, 0])
    assert np.allclose(twin.hierarchy.joints[4].offset, [15, 40, 0])
    bodies = [body_from_bvh(m.hierarchy) for m in (twin, motion)]
    expected, posed = (forward(b, bvh_motion_configurations(m, b))[0] for b, m in zip(bodies, (twin, motion)))
    assert np.allclose(posed[:, :, :3, 3], expected[:, :, :3, 3], atol=1e-9)
    assert np.allclose(_place(bodies[1], posed, "Head_end")[0], [0, 1.7, 0])
    live = JointFramePoser(bodies[1]).link_frames(motion.channel_names, np.deg2rad(motion.frames[1]))
    assert live[list(bodies[1].model.link_names).index("Head_end"), 1, 3] > 1.5  # standing live too
    result = run_primctl("model", "from-bvh", z_up, "-o", tmp_path / "z.urdf")
    assert "1.70 m tall" in result.stderr and "Z up" in result.stderr, result.stderr


def test_show_pose_of_a_recording_without_frames_says_it_has_none(tmp_path):
    # It said "has 0 frames (0..-1), asked for frame 0", a usage error: the file has no pose to draw at all.
    empty = tmp_path / "empty.bvh"
    empty.write_text(FIGURE.split("Frames:")[0] + "Frames: 0\nFrame Time: 0.0083333\n")
    result = run_primctl("show", "pose", f"{empty}@0", "-o", tmp_path / "p.png", check=False)
    assert result.returncode == 3 and "has no frames: no pose to draw" in result.stderr, result.stderr
    assert "0..-1" not in result.stderr and not (tmp_path / "p.png").exists()


def test_a_bvh_of_a_deep_chain_is_written_back_as_read(tmp_path):
    """write_bvh wrote the hierarchy by recursion: a chain of 1,500 joints (read, drawn and modelled without
    trouble) failed with RecursionError, an internal error of `generate -o X.bvh` of a knowledge base learned
    from it."""
    n = 1500
    lines = ["HIERARCHY", "ROOT j0", "{", "  OFFSET 0 0 0", "  CHANNELS 3 Zrotation Xrotation Yrotation"]
    for k in range(1, n):
        lines += [f"JOINT j{k}", "{", "OFFSET 0 1 0", "CHANNELS 1 Zrotation"]
    lines += ["End Site", "{", "OFFSET 0 1 0", "}"] + ["}"] * n
    lines += ["MOTION", "Frames: 2", "Frame Time: 0.01", " ".join(["0"] * (n + 2)),
              " ".join(f"{k % 7}" for k in range(n + 2))]
    deep = tmp_path / "deep.bvh"
    deep.write_text("\n".join(lines) + "\n")
    motion = read_bvh(deep)
    out = tmp_path / "back.bvh"
    write_bvh(out, motion.hierarchy, motion.channel_names, motion.frames, motion.frame_rate)
    again = read_bvh(out)
    assert again.channel_names == motion.channel_names and np.array_equal(again.frames, motion.frames)
    assert [(j.name, j.parent) for j in again.hierarchy.joints] == [(j.name, j.parent) for j in motion.hierarchy.joints]


def test_show_pose_of_a_frame_read_as_missing_says_so(tmp_path, cmu):
    """A frame whose values were taken as missing when read (a value beyond 1e6: a lost frame, warned of) was
    drawn as an empty picture, exit 0, from a BVH and an AMC file alike: it is refused, naming the frame."""
    bvh = tmp_path / "lost.bvh"
    bvh.write_text(FIGURE.replace("5 90 0 0 0 90  0 0 0", "5 90 0 0 0 1e300  0 0 0"))
    text = (cmu / "86_01.amc.gz").read_bytes()
    import gzip

    lines = gzip.decompress(text).decode().splitlines()
    second = lines.index("2") + 1
    lines[second] = "root 1e300 " + " ".join(lines[second].split()[2:])
    amc = tmp_path / "86_01.amc"
    amc.write_text("\n".join(lines[:lines.index("4")]) + "\n")
    (tmp_path / "86.asf").write_bytes((cmu / "86.asf").read_bytes())
    for path in (bvh, amc):
        result = run_primctl("show", "pose", f"{path}@1", "-o", tmp_path / "p.png", check=False)
        assert result.returncode == 3 and "frame 1 was read as missing" in result.stderr, result.stderr
        assert not (tmp_path / "p.png").exists()
        assert run_primctl("show", "pose", f"{path}@0", "-o", tmp_path / "p.png").returncode == 0
        (tmp_path / "p.png").unlink()
