"""Retargeting to the supported robots (python/primctl/kinematics/robots.py, retargeting.py, pipeline/retarget.py;
the core's Retargeter is tested on a synthetic biped in tests/cpp/kinematics/test_retarget.cpp): each robot
loads from its PyPI package, bundled recordings retarget within its limits with the feet on the floor, and the
command line writes, learns and generates robot joint trajectories."""

import csv
import dataclasses
import gzip
import json
import shutil

import numpy as np
import pytest

from conftest import run_primctl
from primctl import _core, data
from primctl.config import ConfigError, RetargetConfig, load_config
from primctl.kinematics.body import Configurations, default_body, motion_configurations
from primctl.kinematics.retargeting import quality, retarget_configurations, within_limits
from primctl.kinematics.robots import KNOWN_ROBOTS, RobotError, UnknownRobot, load_robot, map_path_of
from primctl.mocap import read_asf, read_motion

# A few seconds of each kind of motion (120 fps): walking with turns, and an exercise routine's arm motions.
CLIPS = {"86_01": (0, 720), "13_29": (1200, 1800)}


@pytest.fixture(scope="module")
def human():
    body = default_body()
    clips = {}
    for name, (start, end) in CLIPS.items():
        motion = read_motion(str(data.recording(name)))
        c = motion_configurations(motion, body, motion.skeleton or read_asf(data.CMU / "86.asf"))
        clips[name] = (Configurations(c.base_positions[start:end], c.base_rotations[start:end], c.joints[start:end]),
                       motion.frame_rate)
    return body, clips


@pytest.fixture(scope="module", params=KNOWN_ROBOTS)
def robot(request):
    return load_robot(request.param)


def test_each_robot_loads_from_its_package_with_meshes_and_limits(robot):
    assert robot.urdf_path.endswith(".urdf") and "example-robot-data" in robot.urdf_path
    assert len(robot.joint_names) >= 29
    assert np.all(robot.lower_limits <= robot.upper_limits)
    assert np.all(robot.velocity_limits >= 0) and np.count_nonzero(robot.velocity_limits) >= 29
    visuals = robot.visuals()
    assert len(visuals) >= 20
    assert {v.path.lower().rsplit(".", 1)[1] for v in visuals if v.shape is None} <= {"stl", "dae", "obj"}
    assert {v.shape[0] for v in visuals if v.shape is not None} <= {"box", "cylinder", "sphere"}  # (TALOS's sensors)
    assert len({v.link for v in visuals}) >= 15


@pytest.mark.parametrize("clip", sorted(CLIPS))
def test_a_recording_retargets_within_limits_with_the_feet_on_the_floor(robot, human, clip):
    body, clips = human
    configurations, rate = clips[clip]
    motion = retarget_configurations(robot, body, configurations, rate)
    checked = quality(motion)
    assert checked.frames == len(configurations.joints)
    assert checked.position_violations == 0
    assert checked.velocity_violations == 0, checked.worst_velocity_ratio
    assert checked.floor_penetration <= 0.01
    assert checked.planted_intervals >= 2  # the sliding below is measured over real contacts
    assert checked.sliding_mean <= 0.02, checked.line()
    # The body follows the human: half of the key bodies within 6 cm of their scaled targets.
    assert checked.error_median < 0.06, checked.line()
    # The robot moves (not a rest pose held while the errors are large).
    assert np.ptp(motion.joints, axis=0).max() > 0.3


def test_walking_moves_the_robot_forward_and_plants_each_foot(human):
    body, clips = human
    configurations, rate = clips["86_01"]
    motion = retarget_configurations(load_robot("g1"), body, configurations, rate)
    travelled = np.linalg.norm(motion.base_positions[-1, :2] - motion.base_positions[0, :2])
    assert travelled > 0.5
    assert motion.planted[:, 0].any() and motion.planted[:, 1].any()
    assert not motion.planted.all()  # feet lift while walking


def test_romeos_pelvis_follows_a_walk_with_turns_and_its_planted_feet_hold():
    # Romeo's hip yaw allows 15 degrees at 0.32 rad/s: with its feet's heading held at full weight the solver
    # turned the whole robot to give a swinging foot the human's heading, and the pelvis lagged its target
    # (p95 199 mm on 86_01) while the planted feet slid (16 mm mean). Its map holds the feet's orientation at a
    # low weight (the floor and the pins keep them flat).
    romeo = load_robot("romeo")
    body = default_body()
    motion = read_motion(str(data.recording("86_01")))
    retargeted = retarget_configurations(romeo, body, motion_configurations(motion, body, motion.skeleton),
                                         motion.frame_rate)
    pelvis = retargeted.position_errors[:, [b.name for b in romeo.map.bodies].index("pelvis")]
    checked = quality(retargeted)
    assert np.percentile(pelvis, 95) < 0.1, np.percentile(pelvis, 95)
    assert checked.sliding_mean < 0.005 and checked.velocity_violations == 0, checked.line()


def test_mimic_joints_follow_their_masters():
    romeo = load_robot("romeo")
    names = romeo.joint_names
    assert len(romeo.mimics) >= 20
    joints = np.zeros((1, len(names)))
    joints[0, names.index("LHand")] = 0.5
    out = romeo.with_mimics(joints)
    assert out[0, names.index("LFinger12")] == pytest.approx(0.5)
    assert out[0, names.index("LThumb1")] == pytest.approx(-0.5)  # multiplier -1, inside its limits [-1.06, 0]


def test_within_limits_clamps_positions_and_steps():
    g1 = load_robot("g1")
    knee = g1.joint_names.index("left_knee_joint")
    frames = np.zeros((4, 1))
    frames[1:, 0] = 10.0  # far above the knee's limit, and a jump
    out = within_limits(g1, ["left_knee_joint"], frames, 30.0)
    assert np.all(out <= g1.upper_limits + 1e-12) and np.all(out >= g1.lower_limits - 1e-12)
    steps = np.abs(np.diff(out, axis=0))
    assert np.all(steps <= g1.velocity_limits / 30.0 + 1e-12)
    assert steps[0, knee] == pytest.approx(g1.velocity_limits[knee] / 30.0)


def test_an_unknown_robot_lists_the_known_ones():
    with pytest.raises(UnknownRobot, match="known: talos, romeo, icub, g1"):
        map_path_of("nao")
    result = run_primctl("retarget", data.recording("86_01"), "--robot", "nao", "-o", "x.csv", check=False)
    assert result.returncode == 2 and "known: talos, romeo, icub, g1" in result.stderr


def test_a_map_naming_a_missing_link_or_a_broken_field_says_where(tmp_path):
    shipped = map_path_of("g1")
    text = open(shipped).read()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('robot = "left_elbow_link"', 'robot = "left_elbow"'))
    robot = load_robot(str(bad))
    with pytest.raises(RobotError, match="bad.toml: key body 'left_forearm': robot link 'left_elbow' is not in"):
        robot.retargeter(default_body().model)
    bad.write_text(text.replace("position_weight = 1.0", "position_weight = -1", 1))
    with pytest.raises(RobotError, match=r"bad.toml: body\[\d+\].position_weight must be a number in \[0, 1e\+06\]"):
        load_robot(str(bad))
    # A weight so large that its squared residual overflows retargeted to a key-body error of 569 mm median
    # (against 9), exit status 0.
    bad.write_text(text.replace("position_weight = 2.0", "position_weight = 1e308", 1))
    with pytest.raises(RobotError, match=r"bad.toml: body\[0\].position_weight must be a number in \[0, 1e\+06\], "
                                         r"got 1e\+308"):
        load_robot(str(bad))
    bad.write_text(text.replace('urdf = "package://example-robot-data/', 'urdf = "package://no-such-package/'))
    with pytest.raises(RobotError, match="is not found"):
        load_robot(str(bad))


def test_a_map_with_sole_points_that_are_no_numbers_is_refused_naming_the_field(tmp_path):
    # nan or inf in a sole (TOML has both) was taken: retarget exited 0 with key-body errors of "nan mm" (inf),
    # or a floor check that nan made pass (nan), on a trajectory retargeted with no floor.
    text = open(map_path_of("g1")).read()
    bad = tmp_path / "sole.toml"
    for value in ("nan", "inf", "-inf"):
        bad.write_text(text.replace("[-0.066, -0.038, -0.035]", f"[-0.066, -0.038, {value}]", 1))
        with pytest.raises(RobotError, match=r"sole.toml: foot\[0\].sole must be a list of \[x, y, z\] points "
                                             r"\(finite numbers"):
            load_robot(str(bad))
    result = run_primctl("retarget", data.recording("86_01"), "--robot", bad, "-o", tmp_path / "x.csv", check=False)
    assert result.returncode == 3 and "foot[0].sole" in result.stderr and not (tmp_path / "x.csv").exists()


def test_a_map_with_integers_past_any_float_is_refused_naming_the_field(tmp_path):
    # TOML integers have no bound: a weight or a sole coordinate written as 20 digits or more (past int64)
    # escaped as numpy's TypeError from isfinite, exit status 70. One within float64's range is that float (a
    # weight above the bound is refused as 1e60 is); one past it (400 digits) is no number.
    text = open(map_path_of("g1")).read()
    bad = tmp_path / "big.toml"
    for replaced, field in ((("position_weight = 2.0", f"position_weight = {'9' * 60}"), r"body\[0\].position_weight"),
                            (("position_weight = 2.0", f"position_weight = {'9' * 400}"), r"body\[0\].position_weight"),
                            (("[-0.066, -0.038, -0.035]", f"[-0.066, -0.038, {'9' * 400}]"), r"foot\[0\].sole")):
        bad.write_text(text.replace(*replaced, 1))
        with pytest.raises(RobotError, match=rf"big.toml: {field} must be"):
            load_robot(str(bad))
    result = run_primctl("retarget", data.recording("86_01"), "--robot", bad, "-o", tmp_path / "x.csv", check=False)
    assert result.returncode == 3 and "foot[0].sole" in result.stderr and not (tmp_path / "x.csv").exists()
    bad.write_text(text.replace("position_weight = 2.0", "position_weight = 99999999999999999999", 1)
                   .replace("position_weight = 1.0", "position_weight = 100000000000000000000", 1))
    with pytest.raises(RobotError, match=r"big.toml: body\[0\].position_weight must be a number in \[0, 1e\+06\]"):
        load_robot(str(bad))
    bad.write_text(text.replace("[-0.066, -0.038, -0.035]", "[-0.066, -0.038, 10000000000000000000000]", 1))
    assert load_robot(str(bad)).map.feet[0].sole[0][2] == 1e22


def test_a_map_whose_names_the_live_engine_cannot_carry_is_refused_before_any_run(tmp_path):
    # A key body named "left hand" retargeted and learned, but `start --robot` then died in primd ("robot.body
    # line 'left hand lwrist ...' is not 'name human_link ...'"), naming neither the map nor the field: primd's
    # configuration carries each key body as one line of words.
    text = open(map_path_of("g1")).read()
    bad = tmp_path / "names.toml"
    for old, new, field in (('name = "left_hand"', 'name = "left hand"', r"body\[\d+\].name"),
                            ('parent = "left_forearm"', 'parent = "left forearm"', r"body\[\d+\].parent"),
                            ('robot = "left_elbow_link"', 'robot = "left elbow_link"', r"body\[\d+\].robot"),
                            ('body = "right_foot"', 'body = "right foot"', r"foot\[1\].body"),
                            ('name = "g1"', 'name = "g1\\nrobot.urdf = x"', "robot.name")):
        assert old in text
        bad.write_text(text.replace(old, new, 1))
        with pytest.raises(RobotError, match=f"names.toml: {field} must be"):
            load_robot(str(bad))
    bad.write_text(text.replace('name = "left_hand"', 'name = "left hand"'))
    result = run_primctl("retarget", data.recording("86_01"), "--robot", bad, "-o", tmp_path / "x.csv", check=False)
    assert result.returncode == 3 and "body[4].name must be a name (one word, without spaces), got 'left hand'" \
        in result.stderr


def test_a_urdf_that_does_not_load_says_why(tmp_path):
    urdf = tmp_path / "broken.urdf"
    # (a floating joint below the root: root link a holds c as well; a root whose one child floats is left out)
    urdf.write_text("<robot name='x'><link name='a'/><joint name='j' type='floating'><parent link='a'/>"
                    "<child link='b'/></joint><link name='b'/><joint name='k' type='fixed'><parent link='a'/>"
                    "<child link='c'/></joint><link name='c'/></robot>")
    (tmp_path / "broken.toml").write_text(open(map_path_of("g1")).read().replace(
        'urdf = "package://example-robot-data/robots/g1_description/urdf/g1_29dof_rev_1_0.urdf"', 'urdf = "broken.urdf"'))
    with pytest.raises(RobotError, match="joint 'j' \\(to link 'b'\\) is floating; only the root link floats"):
        load_robot(str(urdf))
    result = run_primctl("retarget", data.recording("86_01"), "--robot", urdf, "-o", tmp_path / "x.csv", check=False)
    assert result.returncode == 3 and "is floating; only the root link floats" in result.stderr
    result = run_primctl("retarget", data.recording("86_01"), "--robot", tmp_path / "none.urdf", "-o",
                         tmp_path / "x.csv", check=False)
    assert result.returncode == 3 and "none.urdf: no such file" in result.stderr


def test_a_robot_file_beside_its_map_is_a_robot(tmp_path):
    # Any robot: a URDF with its map FILE.toml beside it (here a copy of the G1 and its map).
    g1 = load_robot("g1")
    shutil.copy(g1.urdf_path, tmp_path / "mine.urdf")
    (tmp_path / "mine.toml").write_text(open(map_path_of("g1")).read().replace(
        'urdf = "package://example-robot-data/robots/g1_description/urdf/g1_29dof_rev_1_0.urdf"', 'urdf = "mine.urdf"'))
    mine = load_robot(str(tmp_path / "mine.urdf"))
    assert mine.joint_names == g1.joint_names and mine.spec == str(tmp_path / "mine.toml")


def test_retarget_settings_come_from_the_retarget_table(tmp_path):
    assert [f.name for f in dataclasses.fields(RetargetConfig)] == \
        [f["name"] for f in _core.RetargetSettings.fields()]
    path = tmp_path / "r.toml"
    path.write_text("[retarget]\ncontact_height = 0.02\nplanted_weight = 9.0\n")
    core = load_config(path).retarget.to_core()
    assert core.contact_height == 0.02 and core.planted_weight == 9.0
    path.write_text("[retarget]\nframe_rate = 50.0\n")
    with pytest.raises(ConfigError, match="retarget.frame_rate is derived from the recording"):
        load_config(path)
    path.write_text("[retarget]\ncontact_speed = -1.0\n")
    with pytest.raises(ConfigError, match=r"retarget.contact_speed = -1.0 is out of range \[0, 100\]"):
        load_config(path)


def _rows(path):
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    return rows[0], np.array(rows[1:], dtype=float)


def _generated_rows(path):
    """A generated motion's CSV: its header, the joints' values (time first) and each frame's (primitive, name)."""
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    assert rows[0][-2:] == ["primitive", "name"]
    return rows[0][:-2], np.array([r[:-2] for r in rows[1:]], dtype=float), [(int(r[-2]), r[-1]) for r in rows[1:]]


def test_retarget_writes_csv_and_json_by_urdf_joint_name(tmp_path):
    clip = tmp_path / "clip.amc"
    # Two seconds of 86_01 as an AMC file of its own (the frames' lines kept as they are).
    lines = gzip.open(data.recording("86_01"), "rt").read().splitlines()
    header = lines[:lines.index("1")]
    frames = []
    for line in lines[len(header):]:
        if line.strip().isdigit():
            if len(frames) == 240:
                break
            frames.append([line])
        else:
            frames[-1].append(line)
    clip.write_text("\n".join(header + [l for f in frames for l in f]) + "\n")
    shutil.copy(data.CMU / "86.asf", tmp_path / "clip.asf")
    result = run_primctl("retarget", clip, "--robot", "talos", "-o", tmp_path / "m.csv")
    assert "0 position / 0 velocity limit violations" in result.stderr
    talos = load_robot("talos")
    names, values = _rows(tmp_path / "m.csv")
    assert names == ["time"] + talos.joint_names
    assert len(values) == 240 and values[1, 0] == pytest.approx(1 / 120, abs=1e-6)
    q = values[:, 1:]
    assert np.all(q >= talos.lower_limits - 1e-6) and np.all(q <= talos.upper_limits + 1e-6)
    run_primctl("retarget", clip, "--robot", "talos", "-o", tmp_path / "m.json")
    document = json.loads((tmp_path / "m.json").read_text())
    assert document["robot"] == "talos" and document["joint_names"] == talos.joint_names
    assert np.allclose(np.array(document["joints"]), q, atol=2e-6)
    assert len(document["base_quaternions"]) == 240
    result = run_primctl("retarget", clip, "--robot", "talos", "-o", tmp_path / "m.txt", check=False)
    assert result.returncode == 2 and ".csv" in result.stderr


@pytest.fixture(scope="module")
def talos_kb(tmp_path_factory):
    """A knowledge base learned on TALOS from 86_01, and one of its primitives."""
    folder = tmp_path_factory.mktemp("talos")
    kb = folder / "talos.sqlite"
    run_primctl("learn", data.recording("86_01"), "--robot", "talos", "--kb", kb, "--report", folder / "r.json")
    report = json.loads((folder / "r.json").read_text())
    return kb, next(n["id"] for n in report["nodes"] if n["primitive"])


def test_learning_on_a_robot_generates_robot_trajectories(talos_kb, tmp_path):
    kb, primitive = talos_kb
    talos = load_robot("talos")
    run_primctl("generate", "--kb", kb, "--primitive", primitive, "-o", tmp_path / "p.csv")
    names, values, primitives = _generated_rows(tmp_path / "p.csv")
    assert names == ["time"] + talos.joint_names and set(primitives) == {(primitive, "")}
    q, rate = values[:, 1:], 1 / values[1, 0]
    assert len(q) > 10 and np.ptp(q, axis=0).max() > 0.05
    assert np.all(q >= talos.lower_limits - 1e-6) and np.all(q <= talos.upper_limits + 1e-6)
    assert np.all(np.abs(np.diff(q, axis=0)) <= talos.velocity_limits / rate * (1 + 1e-4) + 2e-6)
    run_primctl("generate", "--kb", kb, "--primitive", primitive, "-o", tmp_path / "p.json")
    assert "channels of robot talos" in run_primctl("kb", "info", kb).stdout
    assert json.loads((tmp_path / "p.json").read_text())["joint_names"] == talos.joint_names
    result = run_primctl("sequence", "--kb", kb, "--from", primitive, "--sample", 3, "--export", tmp_path / "s.csv")
    names, values, primitives = _generated_rows(tmp_path / "s.csv")
    assert names == ["time"] + talos.joint_names and len(values) >= len(q) and primitives[0] == (primitive, "")
    # The knowledge base keeps its joint space: the human body's input is refused.
    result = run_primctl("learn", data.recording("86_09"), "--kb", kb, check=False)
    assert result.returncode == 5 and "robot talos's joint space" in result.stderr
    # A named primitive's exports carry its name (CSV quoted where it must be; JSON: the parts of the motion).
    run_primctl("kb", "name", kb, primitive, 'step, "left"')
    run_primctl("generate", "--kb", kb, "--primitive", primitive, "-o", tmp_path / "named.csv")
    names, values, primitives = _generated_rows(tmp_path / "named.csv")
    assert names == ["time"] + talos.joint_names and set(primitives) == {(primitive, 'step, "left"')}
    run_primctl("generate", "--kb", kb, "--primitive", primitive, "-o", tmp_path / "named.json")
    assert json.loads((tmp_path / "named.json").read_text())["primitives"] == [
        {"primitive": primitive, "name": 'step, "left"', "first_frame": 0, "frames": len(values)}]
    run_primctl("kb", "name", kb, primitive, "--clear")


def test_an_export_of_the_wrong_kind_is_refused_before_the_sequence_is_made(talos_kb, tmp_path):
    # `sequence --export s.json` on a human-body knowledge base (or .txt on a robot one) printed the sequence,
    # generated its motion, then refused the file name with status 2.
    kb, primitive = talos_kb
    human = tmp_path / "human.sqlite"
    run_primctl("learn", data.recording("86_01"), "--kb", human)
    for knowledge_base, export, says in ((human, "s.json", "written as CSV"), (kb, "s.txt", "written as .csv")):
        result = run_primctl("sequence", "--kb", knowledge_base, "--from", primitive, "--sample", 2, "--export",
                             tmp_path / export, check=False)
        assert result.returncode == 2 and says in result.stderr and result.stdout == ""
        assert not (tmp_path / export).exists()


def test_a_robot_knowledge_base_whose_map_is_gone_says_so(tmp_path):
    # The knowledge base keeps its robot's map by path: moved, `generate` said only "MAP.toml: no such file".
    text = open(map_path_of("g1")).read().replace(
        "package://example-robot-data/robots/g1_description/urdf/g1_29dof_rev_1_0.urdf", load_robot("g1").urdf_path)
    mine = tmp_path / "mine.toml"
    mine.write_text(text)
    kb = tmp_path / "g1.sqlite"
    run_primctl("learn", data.recording("86_01"), "--robot", mine, "--kb", kb, "--report", tmp_path / "r.json")
    primitive = next(n["id"] for n in json.loads((tmp_path / "r.json").read_text())["nodes"] if n["primitive"])
    mine.rename(tmp_path / "moved.toml")
    for command in (["generate", "--kb", kb, "--primitive", primitive, "-o", tmp_path / "p.csv"],
                    ["show", "primitive", primitive, "--kb", kb, "-o", tmp_path / "p.gif"]):
        result = run_primctl(*command, check=False)
        assert result.returncode == 3, result.stderr
        assert f"{kb}: learned in robot g1's joint space ({mine}), which cannot be loaded here: {mine}: no such " \
               f"file" in result.stderr


def test_retargeting_markers_says_how_the_ik_fitted_the_body(tmp_path):
    # From markers the robot follows the body the IK fitted; retarget computed how well it fitted and printed only
    # the robot's checks (against that body): a capture fitted at 55 mm RMS looked like a good retarget. `learn`
    # prints the fit.
    import re

    take = data.capture("pig_movement")
    result = run_primctl("retarget", take, "--robot", "g1", "-o", tmp_path / "m.csv")
    fitted = re.search(r"^IK on pig_movement.c3d: marker RMS median ([\d.]+) mm, 95th percentile [\d.]+ mm; "
                       r"[\d.]+ % of frames converged, (\d+) poor fits .*, 0 with too few markers$", result.stderr,
                       re.MULTILINE)
    assert fitted, result.stderr
    # (learn fits the same frames at its own pace: the same figures within a fraction of a millimetre)
    learned = run_primctl("learn", take, "--report", tmp_path / "r.json")
    report = json.loads((tmp_path / "r.json").read_text())["ik"]
    fit = report[str(take)]
    assert abs(float(fitted.group(1)) - fit["marker_error_mm"]["median"]) < 1.0 and "IK on" in learned.stderr
    assert int(fitted.group(2)) == fit["poor_fit_frames"]
    joints = run_primctl("retarget", data.recording("86_01"), "--robot", "g1", "-o", tmp_path / "j.csv")
    assert "IK on" not in joints.stderr


def test_dae_meshes_are_turned_to_their_up_axis():
    # iCub's COLLADA files are Y_UP: turned, its foot lies along the robot's forward axis (x), not sideways.
    from primctl.view.meshes import _mesh_file

    icub = load_robot("icub")
    foot = next(v for v in icub.visuals() if v.path.endswith("icub_l_foot.dae"))
    vertices, _ = _mesh_file(foot.path)
    placed = vertices @ foot.origin[:3, :3].T
    extent = np.ptp(placed, axis=0)
    assert extent[0] > 2 * extent[1]


@pytest.mark.parametrize("name", ["talos", "icub"])
def test_a_robot_is_drawn_on_its_meshes_facing_the_camera(name):
    from primctl.view.robot_poses import robot_motion_poses, robot_renderer
    from primctl.view.skeleton import BACKGROUND

    robot = load_robot(name)
    rest = np.clip(np.zeros((1, len(robot.joint_names))), robot.lower_limits, robot.upper_limits)
    poses = robot_motion_poses(robot, rest, 30.0, name)
    # On the floor: its lowest sole point at z = 0.
    frame = poses.link_frames[0, robot.foot_links()[0]]
    assert min((frame[:3, :3] @ p + frame[:3, 3])[2] for p in robot.map.feet[0].sole) == pytest.approx(0, abs=1e-9)
    renderer = robot_renderer(robot, width=240, height=180, supersample=1)
    try:
        picture = renderer.render(poses.link_frames[0]).astype(int)
        # The robot's left foot is on the picture's right (it faces the camera), its pelvis over its feet.
        left = renderer.world @ frame
    finally:
        renderer.close()
    body = np.abs(picture - np.array(BACKGROUND) * 255).sum(axis=2) > 60
    assert 0.03 < body.mean() < 0.6
    rows, cols = np.nonzero(body)
    assert np.ptp(rows) > 0.6 * 180  # the whole robot fits, from head to feet
    pelvis = renderer.world @ poses.link_frames[0, 0]
    view = renderer.view
    projected = [view @ f[:, 3] for f in (left, pelvis)]
    assert projected[0][0] > projected[1][0]  # the left foot right of the pelvis in camera space


def test_show_draws_a_robot_pose_and_a_robot_primitive(talos_kb, tmp_path):
    from PIL import Image

    run_primctl("show", "pose", f"{data.recording('13_29')}@300", "--robot", "g1", "-o", tmp_path / "pose.png")
    picture = np.asarray(Image.open(tmp_path / "pose.png"))
    assert picture.shape[2] == 3 and picture.std() > 10
    kb, primitive = talos_kb
    result = run_primctl("show", "primitive", primitive, "--kb", kb, "-o", tmp_path / "p.png")
    assert "frames" in result.stderr
    strip = np.asarray(Image.open(tmp_path / "p.png"))
    assert strip.shape[1] == 6 * 480  # six frames side by side
    # TALOS's meshes are drawn in their materials' colours (its orange grippers), not the bones' beige.
    orange = (strip[:, :, 0] > 180) & (strip[:, :, 1] > 80) & (strip[:, :, 1] < 170) & (strip[:, :, 2] < 60)
    assert orange.sum() > 50


def _limits_as_written(robot, names, times, q):
    """What a reader of a written trajectory sees: the values outside their joint's position limits, and the
    largest ratio of a step's speed (from the file's own time column) to its joint's velocity limit."""
    assert list(names) == robot.joint_names
    outside = int(np.sum((q < robot.lower_limits) | (q > robot.upper_limits)))
    bounded = robot.velocity_limits > 0
    speeds = np.abs(np.diff(q, axis=0))[:, bounded] / np.diff(times)[:, None]
    return outside, float((speeds / robot.velocity_limits[bounded]).max())


def test_a_written_trajectory_is_within_the_limits_as_its_reader_sees_them(tmp_path):
    # TALOS's hip holds its bound -0.349065850399 for seconds of 86_01, Romeo's hip yaw moves at its 0.32 rad/s
    # for most of it: a file that rounds the values (or the times) puts them past the URDF's limits.
    for name in ("talos", "romeo"):
        robot = load_robot(name)
        for ext in ("csv", "json"):
            output = tmp_path / f"{name}.{ext}"
            result = run_primctl("retarget", data.recording("86_01"), "--robot", name, "-o", output)
            assert "0 position / 0 velocity limit violations" in result.stderr
            if ext == "csv":
                header, values = _rows(output)
                names, times, q = header[1:], values[:, 0], values[:, 1:]
            else:
                document = json.loads(output.read_text())
                names, times, q = document["joint_names"], np.array(document["time"]), np.array(document["joints"])
            assert len(q) == 4579 and times[-1] == pytest.approx(4578 / 120, abs=1e-9)
            at_bounds = np.sum(np.isclose(q, robot.lower_limits, atol=1e-6) | np.isclose(q, robot.upper_limits,
                                                                                           atol=1e-6))
            assert at_bounds > 100  # (the test's point: values at their bounds)
            outside, worst = _limits_as_written(robot, names, times, q)
            assert outside == 0, (name, ext)
            assert worst <= 1 + 1e-6, (name, ext, worst)


def test_a_sequence_exported_lists_each_of_its_primitives_even_one_repeated(talos_kb, tmp_path):
    # `sequence --sample` walking a learned self-transition (4 -> 4) printed "... 5 -> 5 -> 4" but its JSON's
    # "primitives" ran the two 5s together into one part: 6 parts for 7 primitives, the boundary lost.
    from primctl.kb.generation import primitive_sequence

    kb, _ = talos_kb
    report = json.loads(run_primctl("kb", "report", kb).stdout)
    loops = sorted({edge["from"] for edge in report["edges"] if edge["from"] == edge["to"]})
    assert loops, report["edges"]

    def repeats(walk):
        return any(a == b for a, b in zip(walk, walk[1:]))

    start, seed = next((node, seed) for node in loops for seed in range(50)
                       if repeats(primitive_sequence(kb, node, sample=3, seed=seed)))
    out = tmp_path / "s.json"
    result = run_primctl("sequence", "--kb", kb, "--from", start, "--sample", 3, "--seed", seed, "--export", out)
    walked = [int(n) for n in result.stdout.split("(probability")[0].replace("-", " ").replace(">", " ").split()
              if n.isdigit()]
    assert len(walked) == 4 and repeats(walked), result.stdout
    document = json.loads(out.read_text())
    parts = document["primitives"]
    assert [part["primitive"] for part in parts] == walked
    assert [part["first_frame"] for part in parts] == list(np.cumsum([0] + [p["frames"] for p in parts[:-1]]))
    assert sum(part["frames"] for part in parts) == len(document["joints"])


def test_a_urdf_given_as_the_robot_is_the_urdf_retargeted_to(tmp_path):
    # `--robot mine.urdf` with mine.toml beside it naming the package's G1 URDF (a copy of the shipped map)
    # retargeted to the package's G1 and said nothing: the limits changed in mine.urdf (a knee stopped at 0.5 rad)
    # were not those the trajectory kept, the left knee went to 1.86 rad.
    g1 = load_robot("g1")
    urdf = open(g1.urdf_path).read()
    knee = urdf.index('name="left_knee_joint"')
    limit = urdf.index("<limit", knee)
    urdf = urdf[:limit] + '<limit lower="-0.1" upper="0.5" effort="139" velocity="20"/>' + \
        urdf[urdf.index("/>", limit) + 2:]
    (tmp_path / "mine.urdf").write_text(urdf)
    shipped = open(map_path_of("g1")).read()
    (tmp_path / "mine.toml").write_text(shipped)
    output = tmp_path / "m.json"
    result = run_primctl("retarget", data.recording("86_01"), "--robot", tmp_path / "mine.urdf", "-o", output,
                         check=False)
    assert result.returncode == 3 and str(tmp_path / "mine.toml") in result.stderr, result.stderr
    assert "robot.urdf" in result.stderr and "mine.urdf" in result.stderr and not output.exists()
    # Its map naming it, the URDF given is the robot: its limits hold.
    (tmp_path / "mine.toml").write_text(shipped.replace(
        'urdf = "package://example-robot-data/robots/g1_description/urdf/g1_29dof_rev_1_0.urdf"', 'urdf = "mine.urdf"'))
    run_primctl("retarget", data.recording("86_01"), "--robot", tmp_path / "mine.urdf", "-o", output)
    document = json.loads(output.read_text())
    assert document["urdf"] == str(tmp_path / "mine.urdf")
    assert max(row[document["joint_names"].index("left_knee_joint")] for row in document["joints"]) <= 0.5


def test_a_marker_take_the_body_does_not_fit_is_warned_of_where_its_trajectory_is_written(tmp_path):
    # The generic body on a real subject (cmu_135_02, 5 cm off): retarget wrote the robot's trajectory and exited 0
    # after "0.0 % of frames converged", without a warning; learn the same. A take that fits is not warned of.
    capture = data.capture("cmu_135_02")
    result = run_primctl("retarget", capture, "--robot", "g1", "-o", tmp_path / "g1.csv")
    warnings = [line for line in result.stderr.splitlines() if line.startswith("warning: IK on cmu_135_02.c3d")]
    assert len(warnings) == 1, result.stderr
    assert "primctl calibrate" in warnings[0] and "--subject" in warnings[0], warnings[0]
    assert (tmp_path / "g1.csv").stat().st_size > 0
    learned = run_primctl("learn", capture, "--report", tmp_path / "r.json")
    assert any(line.startswith("warning: IK on cmu_135_02.c3d") for line in learned.stderr.splitlines()), \
        learned.stderr
    fits = run_primctl("retarget", data.recording("86_09"), "--virtual-markers", "--robot", "g1", "-o",
                       tmp_path / "v.csv")
    assert "IK on 86_09" in fits.stderr and "warning: IK" not in fits.stderr, fits.stderr
