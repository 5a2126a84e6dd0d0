"""Robots as a researcher brings them: the shipped robots' URDFs (example-robot-data) edited as one's own robot
is written (joints named in another language, visuals of shapes or in a namespace, meshes that do not read, a Y-up
export, a blank name), other robots of the package (Bolt: two legs and no torso), maps written wrong (the feet the
other way), knowledge bases whose URDF changed since; each used as `--robot FILE.urdf` with the shipped map copied
beside it, and checked against the URDF's own geometry, the pictures' pixels or the messages' files and fields."""

import itertools
import os
import pathlib
import re

import numpy as np
import pytest

from amc_pieces import first_frames
from conftest import run_primctl
from mirror_poses import posed_and_mirrored
from primctl import KnowledgeBase, data
from primctl.kinematics.robots import ROBOT_MAPS, RobotError, load_robot, resolve_uri
from primctl.live.engine_config import robot_config_lines
from primctl.pipeline.retarget import learned_channels
from primctl.pipeline.segmentation import joint_partner, mirror_map


def robot_copy(folder, robot: str, name: str, edit=lambda urdf: urdf, edit_map=lambda text: text):
    """The shipped robot's URDF written as FOLDER/NAME.urdf after `edit`, its map beside it naming it."""
    text = (pathlib.Path(ROBOT_MAPS) / f"{robot}.toml").read_text()
    urdf = re.search(r'^urdf = "(.*)"', text, re.M).group(1)
    source = resolve_uri(urdf, ROBOT_MAPS)
    (folder / f"{name}.urdf").write_text(edit(open(source, encoding="utf-8").read()))
    (folder / f"{name}.toml").write_text(edit_map(text.replace(f'urdf = "{urdf}"', f'urdf = "{name}.urdf"')))
    return folder / f"{name}.urdf"


def renamed(names: dict):
    """An edit renaming joints (or links) wherever the URDF quotes their names."""
    def edit(urdf):
        for old, new in names.items():
            urdf = urdf.replace(f'"{old}"', f'"{new}"')
        return urdf
    return edit


def mirror_puts_the_robot_in_its_mirror_image(robot, of, sign) -> float:
    """The largest distance (m) of a link of a random pose, mirrored by the map, from where its partner link's
    mirror image is (links paired by their places at rest: mirror images across the URDF's y)."""
    rest, posed, image, _, _ = posed_and_mirrored(robot, of, sign, seed=5, spread=0.5)
    reflect = np.diag([1.0, -1.0, 1.0])
    worst = 0.0
    for a in range(len(rest)):
        partners = [b for b in range(len(rest)) if np.linalg.norm(reflect @ rest[a, :3, 3] - rest[b, :3, 3]) < 1e-4]
        if len(partners) == 1 and abs(rest[a, 1, 3]) > 0.02:  # (a link of one side, with one partner)
            worst = max(worst, float(np.linalg.norm(reflect @ posed[a, :3, 3] - image[partners[0], :3, 3])))
    return worst


def test_a_robot_whose_knees_and_elbows_are_named_without_a_side_gets_no_wrong_mirror_image(tmp_path):
    """iCub with its knees and elbows named in French and Chinese (genou_gauche, 左肘): their names say no side
    primctl reads, so each was taken as a joint of no side, its own partner, though it is off the sagittal plane:
    the mirror image exchanged the hips but left each knee on its own side, a pose that is no mirror image, and
    the tree compared segments with it silently. The map is either the robot's mirror image or none."""
    urdf = robot_copy(tmp_path, "icub", "icub_fr", renamed(
        {"l_knee": "genou_gauche_é", "r_knee": "genou_droit_é", "l_elbow": "左肘", "r_elbow": "右肘"}))
    robot = load_robot(str(urdf))
    assert joint_partner("genou_gauche_é", robot.joint_names) == "genou_gauche_é"  # (no side read in the name)
    found = mirror_map(learned_channels(robot), robot)
    if found is not None:
        worst = mirror_puts_the_robot_in_its_mirror_image(robot, *found)
        assert worst < 1e-4, f"a link {1e3 * worst:.0f} mm from its partner's mirror image"
    # The shipped iCub's map is its mirror image (the check above can tell).
    icub = load_robot("icub")
    assert mirror_puts_the_robot_in_its_mirror_image(icub, *mirror_map(learned_channels(icub), icub)) < 1e-4


def test_a_robot_knowledge_base_whose_urdf_lost_a_joint_it_learned_says_which_files_when_generating(tmp_path):
    """A robot knowledge base learned on one's own URDF, which was edited afterwards (a joint renamed): generate,
    sequence --export and show primitive said "robot icub has no joint(s) ['l_elbow']" without the knowledge base
    or the URDF; now the line names both, as learn's refusal does."""
    urdf = robot_copy(tmp_path, "icub", "mine")
    kb = tmp_path / "mine.sqlite"
    run_primctl("learn", data.recording("86_01"), "--robot", urdf, "--kb", kb, cwd=tmp_path)
    node = next(n for n in KnowledgeBase(kb).primitives)
    urdf.write_text(renamed({"l_elbow": "l_elbow_joint"})(urdf.read_text()))
    for command in (["generate", "--kb", kb, "--primitive", node, "-o", tmp_path / "p.csv"],
                    ["sequence", "--kb", kb, "--from", node, "--sample", "1", "--export", tmp_path / "s.json"],
                    ["show", "primitive", node, "--kb", kb, "-o", tmp_path / "p.gif"]):
        result = run_primctl(*command, cwd=tmp_path, check=False)
        assert result.returncode == 3, result.stderr
        line = result.stderr.strip()
        assert line.startswith(f"primctl: {kb}: ") and str(urdf) in line and "l_elbow" in line, line
        assert "Traceback" not in result.stderr and not (tmp_path / "p.csv").exists()


def _human_sides_exchanged(text: str) -> str:
    """A map's human links of the left and right limbs exchanged (lfemur <-> rfemur, ...)."""
    return re.sub(r'human = "([lr])(humerus|radius|wrist|femur|tibia|foot)"',
                  lambda m: f'human = "{"r" if m.group(1) == "l" else "l"}{m.group(2)}"', text)


def _feet_listed_right_first(text: str) -> str:
    head, left, right = text.split("\n[[foot]]")
    return f"{head}\n[[foot]]{right.rstrip()}\n\n[[foot]]{left}"


def test_a_map_whose_left_foot_follows_the_humans_right_one_is_refused_naming_the_foot(tmp_path):
    """A map whose every key body of a side follows the human's other side (the robot's left leg and arm on the
    human's rfemur, rhumerus ...), or whose feet are listed right then left: the core reads left and right from the
    feet, so every side check it makes was met and the take was retargeted as a mirror image, the robot's left limbs
    following the human's right ones (key-body error 40 mm median against 7 on iCub), exit 0. The feet are listed
    left, then right (docs/retargeting.md): a first foot following a human right foot is refused, naming it."""
    take = tmp_path / "86_01.amc"
    take.write_text(first_frames(data.recording("86_01"), 240))
    (tmp_path / "86.asf").write_text((data.CMU / "86.asf").read_text())
    for name, edit in (("mirrored", _human_sides_exchanged), ("feet", _feet_listed_right_first)):
        urdf = robot_copy(tmp_path, "icub", name, edit_map=edit)
        result = run_primctl("retarget", take, "--robot", urdf, "-o", tmp_path / f"{name}.csv", cwd=tmp_path,
                             check=False)
        assert result.returncode == 3, (name, result.stderr)
        assert result.stderr.startswith(f"primctl: {tmp_path / name}.toml: foot[0]") and "rfoot" in result.stderr, \
            result.stderr
        assert not (tmp_path / f"{name}.csv").exists()
    # The map as shipped, copied, retargets.
    run_primctl("retarget", take, "--robot", robot_copy(tmp_path, "icub", "as_shipped"), "-o", tmp_path / "ok.csv",
                cwd=tmp_path)


def _first_visual_mesh(urdf: str, filename: str) -> str:
    """The URDF with its first visual's mesh file replaced by `filename`."""
    return re.sub(r'(<visual>.*?<mesh filename=")[^"]*(")', lambda m: m.group(1) + filename + m.group(2), urdf,
                  count=1, flags=re.S)


def _show_pose(folder, urdf):
    take = folder / "86_01.amc"
    if not take.exists():
        take.write_text(first_frames(data.recording("86_01"), 120))
        (folder / "86.asf").write_text((data.CMU / "86.asf").read_text())
    output = folder / f"{urdf.stem}.png"
    return run_primctl("show", "pose", f"{take}@100", "--robot", urdf, "-o", output, cwd=folder, check=False), output


def test_a_mesh_file_that_cannot_be_read_is_drawn_without_and_said_naming_it(tmp_path):
    """A visual's mesh that exists but cannot be read (an empty COLLADA file, a VRML file trimesh has no loader of)
    ended `show pose --robot` in an internal error (DaeMalformedError, NotImplementedError; exit 70). Its link is
    now drawn without it, as for a mesh not found, with a warning naming the file."""
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "empty.dae").write_text("")
    (tmp_path / "meshes" / "chest.wrl").write_text("#VRML V2.0 utf8\n")
    for name, mesh in (("empty_dae", "meshes/empty.dae"), ("vrml", "meshes/chest.wrl")):
        urdf = robot_copy(tmp_path, "icub", name, lambda text: _first_visual_mesh(text, mesh))
        result, output = _show_pose(tmp_path, urdf)
        assert result.returncode == 0, result.stderr
        assert "internal error" not in result.stderr and "warning" in result.stderr
        assert mesh.split("/")[1] in result.stderr and output.exists(), result.stderr


def test_a_visual_whose_numbers_do_not_parse_is_refused_naming_the_urdf_and_attribute(tmp_path):
    """A visual's mesh scale written with commas, a material's colour as a word, an origin with two numbers: `show
    pose --robot` said "could not convert string to float: '1,1,1'" (or "could not broadcast ...") with exit
    status 2, as for bad options, naming neither the URDF nor the attribute. Now exit 3 naming both."""
    edits = {"scale": (lambda text: text.replace('scale="1 1 1"', 'scale="1,1,1"', 1), 'scale="1,1,1"'),
             "rgba": (lambda text: text.replace("<link ", '<material name="painted"><color rgba="red"/></material>'
                                                "<link ", 1), 'rgba="red"'),
             "xyz": (lambda text: re.sub(r'(<visual>\s*<origin xyz=")[^"]*(")', r"\g<1>0 0\g<2>", text, count=1),
                     '<visual>\n            <origin xyz="0 0"')}
    for attribute, (edit, written) in edits.items():
        urdf = robot_copy(tmp_path, "icub", f"bad_{attribute}", edit)
        assert written in urdf.read_text()
        result, output = _show_pose(tmp_path, urdf)
        assert result.returncode == 3, (attribute, result.stderr)
        assert str(urdf) in result.stderr and attribute in result.stderr and "Traceback" not in result.stderr, \
            result.stderr
        assert not output.exists()


def test_a_robot_standing_along_y_is_said_to_lie_not_to_be_in_another_unit(tmp_path):
    """A URDF exported Y-up (the whole iCub under a root turned -90 degrees about x): the warning said its pelvis
    was 2.2e-06 m above its feet and asked whether the file was in another unit, with the core's refusal after it;
    its lengths are right, the robot lies along y. The warning says so, naming the axis, and the run is refused
    (exit 3) as before."""
    def lying(urdf):
        return urdf.replace('<robot name="iCub">', '<robot name="iCub"><link name="y_up_root"/><joint name="y_up" '
                            'type="fixed"><parent link="y_up_root"/><child link="base_link"/><origin xyz="0 0 0" '
                            'rpy="-1.5707963 0 0"/></joint>', 1)
    urdf = robot_copy(tmp_path, "icub", "lying", lying)
    result, _ = _show_pose(tmp_path, urdf)
    assert result.returncode == 3, result.stderr
    warning = [line for line in result.stderr.splitlines() if "warning" in line and "lying.urdf" in line]
    assert len(warning) == 1 and "along y" in warning[0] and "another unit" not in warning[0], result.stderr


def test_a_robot_named_blank_is_refused_or_named_after_its_urdf_and_the_live_engine_knows_it_is_on_a_robot(tmp_path):
    """A map whose robot.name is " " (or a URDF <robot name=" "> with the map naming none): the live engine reads
    its configuration's values trimmed, took `robot.name = ` for an engine on no robot and stopped at once, "joints:
    48 names for joints input of 32 joints" (exit 6). A blank map name is refused naming the field; a blank URDF
    name gives way to the URDF file's name."""
    urdf = robot_copy(tmp_path, "icub", "blank", edit_map=lambda text: text.replace('name = "icub"', 'name = " "', 1))
    with pytest.raises(RobotError, match="robot.name"):
        load_robot(str(urdf))
    urdf = robot_copy(tmp_path, "icub", "unnamed", lambda text: text.replace('<robot name="iCub">', '<robot name=" ">'),
                      lambda text: text.replace('name = "icub"\n', "", 1))
    robot = load_robot(str(urdf))
    assert robot.name == "unnamed"
    line = next(line for line in robot_config_lines(robot) if line.startswith("robot.name ="))
    assert line.partition("=")[2].strip() == "unnamed"


BOLT_MAP = """[robot]
name = "bolt"
urdf = "bolt.urdf"
""" + "".join(f"""
[[body]]
name = "{name}"
human = "{human}"
robot = "{link}"
{f'parent = "{parent}"' if parent else 'position_weight = 2.0'}
""" for name, human, link, parent in [("pelvis", "root", "base_link", "")] + [
    (f"{side}_{part}", f"{side[0]}{bone}", f"F{side[0].upper()}_{link}", parent.format(side=side))
    for side in ("left", "right") for part, bone, link, parent in [
        ("thigh", "femur", "UPPER_LEG", "pelvis"), ("shin", "tibia", "LOWER_LEG", "{side}_thigh"),
        ("foot", "foot", "FOOT", "{side}_shin")]]) + "".join(
    f'\n[[foot]]\nbody = "{side}_foot"\nsole = [[0.0, 0.0, 0.0]]\n' for side in ("left", "right"))


def test_a_robot_without_a_torso_is_drawn_whole_in_a_pose(tmp_path):
    """Bolt (example-robot-data: two legs under a base, no torso, arms or head), its meshes painted red: `show pose
    --robot` and the live view set its camera for the robot's height, its highest link origin above its soles
    (the base, 0.5 m), and drew it from so near that its legs left the picture's bottom edge. The robot's camera
    now stands back until the robot at rest is in the picture: no red on the picture's edges."""
    from PIL import Image

    from primctl.view.robot_poses import LIVE_MERGE_DIGITS, robot_motion_poses, robot_renderer

    bolt = resolve_uri("package://example-robot-data/robots/bolt_description/robots/bolt.urdf", ".")
    urdf = open(bolt, encoding="utf-8").read().replace("package://example-robot-data/", pathlib.Path(
        resolve_uri("package://example-robot-data/robots", ".")).parent.as_uri() + "/")
    (tmp_path / "bolt.urdf").write_text(re.sub(r'<color rgba="[^"]*"/>', '<color rgba="1 0 0 1"/>', urdf))
    (tmp_path / "bolt.toml").write_text(BOLT_MAP)
    result, output = _show_pose(tmp_path, tmp_path / "bolt.urdf")
    assert result.returncode == 0 and "not found" not in result.stderr, result.stderr
    picture = np.asarray(Image.open(output).convert("RGB")).astype(int)
    painted = (picture[..., 0] > 100) & (picture[..., 1] < 60) & (picture[..., 2] < 60)
    assert painted.mean() > 0.01  # (the robot is drawn)
    edges = np.concatenate([painted[0], painted[-1], painted[:, 0], painted[:, -1]])
    assert not edges.any(), f"{edges.sum()} red pixels on the picture's edges (bottom row: {painted[-1].sum()})"
    # The live view's renderer (its meshes simplified, no supersampling), the robot at rest.
    robot = load_robot(str(tmp_path / "bolt.urdf"))
    rest = robot_motion_poses(robot, np.zeros((1, len(robot.joint_names))), 30.0, "rest")
    renderer = robot_renderer(robot, LIVE_MERGE_DIGITS, supersample=1)
    try:
        picture = renderer.render(rest.link_frames[0]).astype(int)
    finally:
        renderer.close()
    painted = (picture[..., 0] > 100) & (picture[..., 1] < 60) & (picture[..., 2] < 60)
    assert painted.mean() > 0.01 and not np.concatenate([painted[0], painted[-1], painted[:, 0], painted[:, -1]]).any()


def test_a_package_uri_is_found_in_a_ros_package_path_naming_the_package_itself(tmp_path, monkeypatch):
    """ROS_PACKAGE_PATH lists packages or folders holding them (ROS 1: `export ROS_PACKAGE_PATH=~/mine_description:
    $ROS_PACKAGE_PATH`): a mesh package://mine_description/meshes/foot.stl was looked for in
    ~/mine_description/mine_description/... only, not found, and the robot drawn without its meshes."""
    package = tmp_path / "src" / "mine_description"
    (package / "meshes").mkdir(parents=True)
    (package / "meshes" / "foot.stl").write_text("solid foot\nendsolid foot\n")
    (package / "package.xml").write_text("<package><name>mine_description</name></package>\n")
    monkeypatch.delenv("PRIMCTL_PACKAGE_PATH", raising=False)
    for listed in (package, tmp_path / "src"):
        monkeypatch.setenv("ROS_PACKAGE_PATH", f"{tmp_path / 'elsewhere'}{os.pathsep}{listed}")
        found = resolve_uri("package://mine_description/meshes/foot.stl", str(tmp_path))
        assert found is not None and os.path.samefile(found, package / "meshes" / "foot.stl"), (listed, found)
    assert resolve_uri("package://other_description/meshes/foot.stl", str(tmp_path)) is None


def test_a_live_view_that_cannot_draw_the_robot_says_why_at_the_end_of_the_session(tmp_path):
    """`start --robot` on a URDF whose visual the view refuses (a mesh scale written with commas), a page open: the
    view's drawing thread stopped on it, and the session ended on "live view: drew 0 of 1200 poses" with no word
    of why (only the page's notices had it). The line now says why."""
    import shutil

    from conftest import start_with_a_page
    from primctl.live.netns import TEST_URL

    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    urdf = robot_copy(tmp_path, "icub", "commas", lambda text: text.replace('scale="1 1 1"', 'scale="1,1,1"', 1))
    take = tmp_path / "86_01.amc"
    take.write_text(first_frames(data.recording("86_01"), 600))
    (tmp_path / "86.asf").write_text((data.CMU / "86.asf").read_text())
    result = start_with_a_page(tmp_path, ["--source", take, "--robot", urdf, "--speed", "4", "--url", TEST_URL,
                                          "--quiet"], port=8791)
    assert result.returncode == 0, result.stdout + result.stderr
    drew = [line for line in result.stdout.splitlines() if line.startswith("live view: drew")]
    assert len(drew) == 1 and "drew 0 of" in drew[0], result.stdout
    assert "the skeleton view is off" in drew[0] and "commas.urdf" in drew[0] and "scale" in drew[0], drew[0]


def test_a_live_view_refusal_naming_a_joint_in_another_script_is_answered(tmp_path):
    """The live view asked for a robot primitive's playback whose channels name a joint the robot lacks, 左肘: the
    refusal (400, naming the joint) failed to encode in the HTTP status line (Latin-1), and the request was dropped
    without an answer ("a request failed (UnicodeEncodeError ...)"). It is answered, the name in the body."""
    import urllib.error
    import urllib.request

    from primctl.kb.store import open_knowledge_base
    from primctl.kinematics.body import default_body
    from primctl.view.live import LiveView

    kb_path = tmp_path / "g1.sqlite"
    run_primctl("learn", data.recording("86_01"), "--robot", "g1", "--kb", kb_path, cwd=tmp_path)
    kb = open_knowledge_base(kb_path)
    restored, channels, rate = kb.restore(), kb.meta("channels"), float(kb.meta("processing_rate"))
    node = KnowledgeBase(kb_path).primitives[0]
    kb.close()
    view = LiveView(default_body(), port=0, robot=load_robot("g1"))
    try:
        view.configure(["左肘"] + channels[1:], rate)
        view.start_from(restored)
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(view.url + f"primitive/{node}.gif", timeout=120)
        assert refused.value.code == 400 and "左肘" in refused.value.read().decode()
    finally:
        view.close()


def test_a_urdf_in_the_urdf_namespace_is_drawn_on_its_meshes(tmp_path):
    """`<robot name="iCub" xmlns="http://www.ros.org/wiki/urdf">`: urdfdom loads it by its tags' local names and it
    retargets, but primctl's own reading of its visuals (ElementTree: "{namespace}link") found no link, and
    `show pose --robot` drew it as sticks, without a word of its meshes. It is drawn as the same URDF without the
    namespace is."""
    from PIL import Image

    pictures = []
    for name, edit in (("plain", lambda text: text), ("namespaced", lambda text: text.replace(
            '<robot name="iCub">', '<robot name="iCub" xmlns="http://www.ros.org/wiki/urdf">', 1))):
        urdf = robot_copy(tmp_path, "icub", name, edit)
        result, output = _show_pose(tmp_path, urdf)
        assert result.returncode == 0 and "warning" not in result.stderr, result.stderr
        pictures.append(np.asarray(Image.open(output).convert("RGB")).astype(int))
    assert 'xmlns="http://www.ros.org/wiki/urdf"' in (tmp_path / "namespaced.urdf").read_text()
    assert np.abs(pictures[0] - pictures[1]).max() == 0


def test_a_robots_boxes_cylinders_and_spheres_are_drawn(tmp_path):
    """A URDF of one's own whose visuals are shapes (a box for the chest, cylinders for the limbs: the URDF's
    <box>, <cylinder>, <sphere>): the robot was drawn on its meshes only, so a link with a box was not drawn at all
    and a robot of shapes alone was drawn as sticks, without a word. Painted red, every shape shows."""
    from PIL import Image

    red = '<material name="painted"><color rgba="1 0 0 1"/></material>'
    visual = r"<visual>(.*?)<geometry>\s*<mesh[^>]*/>\s*</geometry>(.*?)</visual>"

    def shaped(urdf, count=1):
        shapes = itertools.cycle(['<box size="0.12 0.1 0.1"/>', '<cylinder radius="0.03" length="0.15"/>',
                                  '<sphere radius="0.05"/>'])
        return re.sub(visual, lambda m: f"<visual>{m.group(1)}<geometry>{next(shapes)}</geometry>{red}</visual>",
                      urdf, count=count, flags=re.S)
    for name, edit in (("one_box", shaped), ("all_shapes", lambda urdf: shaped(urdf, count=0))):
        urdf = robot_copy(tmp_path, "icub", name, edit)
        assert red in urdf.read_text()
        result, output = _show_pose(tmp_path, urdf)
        assert result.returncode == 0, result.stderr
        picture = np.asarray(Image.open(output).convert("RGB")).astype(int)
        painted = (picture[..., 0] > 100) & (picture[..., 1] < 60) & (picture[..., 2] < 60)
        assert painted.sum() > 200, (name, painted.sum())


def test_a_map_whose_hand_follows_the_humans_foot_is_refused_naming_the_key_body(tmp_path):
    """A map with the left hand on the human's lfoot (a copy-paste slip) retargeted with exit 0, the robot's hand
    chasing the human's foot: the core checked that each key body's robot link hangs below its parent's in the
    URDF, not that its human link hangs below its parent's human link. Now refused (exit 3) naming the key body."""
    take = tmp_path / "86_01.amc"
    take.write_text(first_frames(data.recording("86_01"), 120))
    (tmp_path / "86.asf").write_text((data.CMU / "86.asf").read_text())
    def hand_on_foot(text):
        assert 'human = "lwrist"' in text
        return text.replace('human = "lwrist"', 'human = "lfoot"', 1)
    urdf = robot_copy(tmp_path, "icub", "hand_on_foot", edit_map=hand_on_foot)
    result = run_primctl("retarget", take, "--robot", urdf, "-o", tmp_path / "out.csv", cwd=tmp_path, check=False)
    assert result.returncode == 3, result.stderr
    assert "left_hand" in result.stderr and "lfoot" in result.stderr and "Traceback" not in result.stderr, \
        result.stderr
    assert not (tmp_path / "out.csv").exists()
