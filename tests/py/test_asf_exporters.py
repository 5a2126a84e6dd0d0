"""ASF skeletons as other exporters and hand edits write them (Vicon Blade/Nexus/IQ, MotionBuilder, Blender add-ons,
other labs' converters): comments after a field, commas, several limits on one line, angles in radians, tokens
that are not Acclaim's. What the Acclaim definition allows is read as the same skeleton; what it does not is refused
naming the file, the line and the field (exit 3 on the command line)."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from amc_pieces import asf_in_radians, first_frames
from conftest import run_primctl
from primctl import data
from primctl.kinematics.asf_urdf import skeleton_to_urdf
from primctl.mocap import MocapFormatError, read_amc, read_asf

CMU_ASF = (data.CMU / "86.asf").read_text()


def _asf(tmp_path, text: str, name: str = "86.asf"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _limits(skeleton):
    return {name: bone.limits for name, bone in skeleton.bones.items()}


def test_comments_after_fields_and_commas_are_white_space(tmp_path):
    text = CMU_ASF.replace("dof rx ry rz", "dof rx, ry, rz   # thigh").replace("(-160.0 20.0)", "(-160.0, 20.0)")
    text = text.replace("length 0.45", "length 0.45  # inches / 0.45")
    edited = read_asf(_asf(tmp_path, text))
    original = read_asf(data.CMU / "86.asf")
    assert edited.bones["lfemur"].dofs == ["rx", "ry", "rz"]
    assert _limits(edited) == _limits(original)
    assert edited.length_scale == original.length_scale


def test_limits_of_several_dofs_on_one_line_are_read_as_on_several(tmp_path):
    text = re.sub(r"limits \(-160\.0 20\.0\)\s+\(-70\.0 70\.0\)\s+\(-60\.0 70\.0\)",
                  "limits (-160.0 20.0) (-70.0 70.0) (-60.0 70.0)", CMU_ASF)
    assert text != CMU_ASF
    edited = read_asf(_asf(tmp_path, text))
    assert edited.bones["lfemur"].limits == [(-160.0, 20.0), (-70.0, 70.0), (-60.0, 70.0)]
    assert _limits(edited) == _limits(read_asf(data.CMU / "86.asf"))


def _line_of(text: str, needle: str) -> int:
    return text[:text.index(needle)].count("\n") + 1


@pytest.mark.parametrize("old, new, field", [
    ("dof rx ry rz", "dof rx ry rw", "dof 'rw'"),
    ("dof rx ry rz", "dof rx ry rx", "dof 'rx' is listed twice"),
    ("axis 0 0 20  XYZ", "axis 0 0 20  XYW", "axis order 'XYW'"),
    ("axis 0 0 20  XYZ", "axis 0 0 20  XYZ 7", "axis line"),
    ("order TX TY TZ RX RY RZ", "order TX TY TZ RX RY RX", "root order channel 'rx' is listed twice"),
    ("order TX TY TZ RX RY RZ", "order TX TY TZ RX RY RQ", "root order channel 'rq'"),
    ("axis XYZ", "axis XXZ", "the root's axis order 'XXZ'"),
    ("(-160.0 20.0)", "(20.0 -160.0)", "low <= high"),
    ("(-160.0 20.0)", "(-160.0 20.0 5)", "a limit is"),
])
def test_a_token_that_is_not_acclaims_is_refused_naming_the_line(tmp_path, old, new, field):
    text = CMU_ASF.replace(old, new, 1)
    assert text != CMU_ASF
    path = _asf(tmp_path, text)
    line = _line_of(text, new)
    with pytest.raises(MocapFormatError, match=re.escape(f"86.asf:{line}: ")) as raised:
        read_asf(path)
    assert field in str(raised.value), str(raised.value)


def test_a_skeleton_with_a_token_not_acclaims_is_refused_on_the_command_line(tmp_path):
    # (retarget ended in an internal error, a KeyError of the rotation table; learn and show pose took it)
    text = CMU_ASF.replace("axis 0 0 20  XYZ", "axis 0 0 20  XYW", 1)
    _asf(tmp_path, text)
    amc = tmp_path / "86_01.amc"
    amc.write_text(first_frames(data.recording("86_01"), 20))
    for command in (("learn", amc, "--report", tmp_path / "r.json"), ("show", "pose", f"{amc}@3", "-o",
                                                                      tmp_path / "p.png")):
        result = run_primctl(*command, check=False)
        assert result.returncode == 3, result.stderr
        assert f"86.asf:{_line_of(text, 'XYW')}" in result.stderr and "XYW" in result.stderr, result.stderr
        assert "Traceback" not in result.stderr


def test_a_skeleton_in_radians_has_the_limits_and_axes_of_the_same_skeleton_in_degrees(tmp_path):
    # Its limits and axes were read as degrees: every joint held within a degree or two of its rest (the IK and
    # the virtual markers clamp to the limits), every bone's axes turned by a 57th of what the file says.
    text = asf_in_radians(CMU_ASF)
    assert "angle rad" in text and "(-2.7925268" in text
    radians = read_asf(_asf(tmp_path, text))
    degrees = read_asf(data.CMU / "86.asf")
    for name, bone in degrees.bones.items():
        np.testing.assert_allclose(radians.bones[name].axis, bone.axis, atol=1e-9, err_msg=name)
        np.testing.assert_allclose(radians.bones[name].limits, bone.limits, atol=1e-9, err_msg=name)
    model_limits = [np.array(re.findall(r'<limit lower="([^"]+)" upper="([^"]+)"', skeleton_to_urdf(s)), float)
                    for s in (radians, degrees)]  # the body model's joint limits (radians)
    assert len(model_limits[1]) > 40
    np.testing.assert_allclose(model_limits[0], model_limits[1], atol=1e-9)


def test_an_amc_in_radians_beside_its_radian_skeleton_is_posed_as_in_degrees(tmp_path):
    from asf_orders import bone_positions
    folder = tmp_path / "rad"
    folder.mkdir()
    _asf(folder, asf_in_radians(CMU_ASF))
    lines = []
    for line in first_frames(data.recording("86_01"), 20).splitlines():
        words = line.split()
        if line.startswith(":DEGREES"):
            line = ":RADIANS"
        elif len(words) > 1 and not line.startswith(("#", ":")):
            values = [float(w) for w in words[1:]]
            keep = 3 if words[0] == "root" else 0  # (the root's position stays in length units)
            values = values[:keep] + [np.deg2rad(v) for v in values[keep:]]
            line = " ".join([words[0]] + [f"{v:.12g}" for v in values])
        lines.append(line)
    (folder / "86_01.amc").write_text("\n".join(lines) + "\n")
    reference = tmp_path / "deg"
    reference.mkdir()
    _asf(reference, CMU_ASF)
    (reference / "86_01.amc").write_text(first_frames(data.recording("86_01"), 20))
    _, a, _ = bone_positions(folder / "86_01.amc")
    _, b, _ = bone_positions(reference / "86_01.amc")
    assert np.abs(a - b).max() < 1e-6
    assert read_amc(folder / "86_01.amc").frames.shape == (20, 62)


def _in_millimetres(folder, unit_line: str):
    """86.asf and the first frames of 86_01 with every length (the bones', the root's position) in millimetres,
    under `:units length` unit_line."""
    mm = 25.4 / 0.45  # millimetres per CMU length unit
    folder.mkdir()
    text = re.sub(r"(\n\s+length) ([\d.e+-]+)", lambda m: f"{m.group(1)} {float(m.group(2)) * mm:.6f}",
                  CMU_ASF.replace("  length 0.45", "  UNITS"))
    _asf(folder, text.replace("  UNITS", f"  length {unit_line}"))
    lines = []
    for line in first_frames(data.recording("86_01"), 20).splitlines():
        words = line.split()
        if words[:1] == ["root"]:
            values = [float(w) for w in words[1:]]
            line = "root " + " ".join(f"{v:.8f}" for v in [v * mm for v in values[:3]] + values[3:])
        lines.append(line)
    (folder / "86_01.amc").write_text("\n".join(lines) + "\n")
    return folder / "86_01.amc"


def test_a_skeleton_in_millimetres_under_length_1_is_warned_of_naming_the_unit_line(tmp_path):
    # A Vicon skeleton in millimetres with `length 1.0` spanned 42.8 m to CMU's inch convention, drawn
    # and retargeted without a word.
    amc = _in_millimetres(tmp_path / "one", "1.0")
    result = run_primctl("show", "pose", f"{amc}@5", "-o", tmp_path / "p.png")
    warnings = [line for line in result.stderr.splitlines() if "warning" in line]
    assert len(warnings) == 1 and "86.asf:7:" in warnings[0] and "42.8 m" in warnings[0], result.stderr
    assert "length 25.4" in warnings[0]
    # said in millimetres, it is CMU's body, without a warning
    from asf_orders import bone_positions
    said = _in_millimetres(tmp_path / "said", "25.4")
    cmu = tmp_path / "cmu"
    cmu.mkdir()
    _asf(cmu, CMU_ASF)
    (cmu / "86_01.amc").write_text(first_frames(data.recording("86_01"), 20))
    import warnings as python_warnings
    with python_warnings.catch_warnings():
        python_warnings.simplefilter("error")
        _, a, _ = bone_positions(said)
    _, b, _ = bone_positions(cmu / "86_01.amc")
    assert np.abs(a - b).max() < 1e-6


@pytest.mark.parametrize("dofs", ["rx ry rz l", "tx ty tz rx ry rz"])
def test_a_bones_translation_channels_that_move_it_are_warned_of(tmp_path, dofs):
    # A bone's `l` (its stretch) and tx ty tz were read, then left out of the body without a word.
    translations = [d for d in dofs.split() if not d.startswith("r")]
    femur = re.compile(r"dof rx ry rz\s+limits (\(-160\.0 20\.0\))\s+(\(-70\.0 70\.0\))\s+(\(-60\.0 70\.0\))")
    assert femur.search(CMU_ASF)

    def write(folder, value):
        folder.mkdir()
        limits = dict(zip(("rx", "ry", "rz"), femur.search(CMU_ASF).groups()))
        text = femur.sub(f"dof {dofs}\n    limits " + "\n           ".join(limits.get(d, "(-inf inf)")
                                                                        for d in dofs.split()), CMU_ASF, count=1)
        _asf(folder, text)
        lines = []
        for line in first_frames(data.recording("86_01"), 10).splitlines():
            words = line.split()
            if words[:1] == ["lfemur"]:
                angles = dict(zip(("rx", "ry", "rz"), words[1:]))
                line = " ".join(["lfemur"] + [angles.get(d, str(value)) for d in dofs.split()])
            lines.append(line)
        (folder / "86_01.amc").write_text("\n".join(lines) + "\n")
        return folder / "86_01.amc"

    moved = write(tmp_path / "moved", 2.0)
    assert read_asf(tmp_path / "moved" / "86.asf").bones["lfemur"].dofs == dofs.split()
    assert len(translations) in (1, 3)
    result = run_primctl("show", "pose", f"{moved}@5", "-o", tmp_path / "p.png")
    assert "lfemur" in result.stderr and "translation channels" in result.stderr and "0.113 m" in result.stderr, \
        result.stderr
    still = write(tmp_path / "still", 0.0)
    result = run_primctl("show", "pose", f"{still}@5", "-o", tmp_path / "q.png")
    assert "warning" not in result.stderr, result.stderr


def test_the_subjects_skeleton_written_beside_an_ik_amc_scales_bones_named_with_a_comment(tmp_path):
    # (ik -o X.amc writes the ASF with the subject's lengths: a bone whose name line had a comment kept its length)
    from primctl.kinematics.joint_files import asf_text
    path = _asf(tmp_path, CMU_ASF.replace("name lfemur", "name lfemur   # left thigh"))
    skeleton = read_asf(path)
    longer = dataclasses.replace(skeleton.bones["lfemur"], length=skeleton.bones["lfemur"].length * 1.1)
    scaled = read_asf(_asf(tmp_path, asf_text(dataclasses.replace(skeleton, bones={**skeleton.bones,
                                                                                  "lfemur": longer})), "scaled.asf"))
    assert scaled.bones["lfemur"].length == pytest.approx(skeleton.bones["lfemur"].length * 1.1, rel=1e-5)
    assert scaled.bones["rfemur"].length == skeleton.bones["rfemur"].length


def test_a_bone_the_hierarchy_does_not_place_or_defined_twice_is_refused_naming_it(tmp_path):
    # Without :hierarchy show pose drew the root alone (exit 0) and retarget said the skeleton had no thorax; a bone
    # left out of it was read and drawn nowhere; a second block of a bone's name replaced the first.
    without = CMU_ASF[:CMU_ASF.index(":hierarchy")]
    with pytest.raises(MocapFormatError, match=r"86\.asf:\d+: bone 'lhipjoint' has no place in the skeleton: the "
                                               r"file has no :hierarchy section"):
        read_asf(_asf(tmp_path, without))
    unplaced = CMU_ASF.replace("rwrist rhand rthumb", "rwrist rhand")
    assert unplaced != CMU_ASF
    line = _line_of(CMU_ASF, "name rthumb") - 2  # (its begin)
    with pytest.raises(MocapFormatError, match=rf"86\.asf:{line}: bone 'rthumb' has no place in the skeleton: 1 "
                                               r"bone is not below the root"):
        read_asf(_asf(tmp_path, unplaced))
    block = CMU_ASF[CMU_ASF.index("  begin\n     id 2 "):CMU_ASF.index("  begin\n     id 3 ")]
    twice = CMU_ASF.replace(block, block + block, 1)
    first = _line_of(twice, block)
    with pytest.raises(MocapFormatError, match=rf"bone 'lfemur' is defined twice \(lines {first} and "
                                               rf"{first + block.count(chr(10))}\)"):
        read_asf(_asf(tmp_path, twice))
    amc = tmp_path / "86_01.amc"
    amc.write_text(first_frames(data.recording("86_01"), 10))
    _asf(tmp_path, without)
    result = run_primctl("show", "pose", f"{amc}@3", "-o", tmp_path / "p.png", check=False)
    assert result.returncode == 3 and "no :hierarchy section" in result.stderr, result.stderr


def test_an_amc_in_radians_that_says_degrees_is_warned_of(tmp_path):
    # An exporter that wrote radians under :DEGREES was learned as degrees without a word (every primitive's
    # angles a 57th of the motion's).
    from primctl.mocap.errors import InputWarning
    lines = []
    for line in first_frames(data.recording("86_01"), 600).splitlines():
        words = line.split()
        if len(words) > 1 and not line.startswith(("#", ":")):
            values = [float(w) for w in words[1:]]
            keep = 3 if words[0] == "root" else 0
            line = " ".join([words[0]] + [f"{v:.8f}" for v in values[:keep] + list(np.deg2rad(values[keep:]))])
        lines.append(line)
    said = tmp_path / "said.amc"
    said.write_text("\n".join(lines) + "\n")
    with pytest.warns(InputWarning, match=r"said\.amc: every joint angle of its 600 frames is within \+-\d\.\d\d and "
                                          r"its header says :DEGREES \(line 3\): its values look like radians"):
        read_amc(said, skeleton=data.CMU / "86.asf")
    told = tmp_path / "told.amc"
    told.write_text("\n".join(lines).replace(":DEGREES", ":RADIANS") + "\n")
    degrees = tmp_path / "degrees.amc"
    degrees.write_text(first_frames(data.recording("86_01"), 600))
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_allclose(read_amc(told, skeleton=data.CMU / "86.asf").frames,
                                   read_amc(degrees, skeleton=data.CMU / "86.asf").frames, atol=1e-5)


def _without(text: str, bones) -> str:
    """The skeleton's text without the given leaf bones (their bonedata blocks and their places in :hierarchy), as
    Vicon's and other exporters' skeletons come without fingers, thumbs or toes."""
    for bone in bones:
        name = text.index(f"name {bone}\n")
        text = text[:text.rindex("begin", 0, name)] + text[text.index("end", name) + len("end"):]
        text = re.sub(rf"^\s*\w+ {bone}\n", "", text, flags=re.M)  # (its own line: `lhand lfingers`)
        text = re.sub(rf"^(\s*\w+(?: \w+)*) {bone}\b", r"\1", text, flags=re.M)  # (one of several: `lthumb`)
    return text


def test_a_skeleton_without_fingers_thumbs_or_toes_makes_the_reduced_model_and_poses_its_amc(tmp_path):
    # model from-asf refused such a skeleton ("has no bone 'lfingers', which the body model leaves out ... --full"),
    # and so did everything that builds the body of an AMC's own skeleton (show pose, retarget, generate), the advice
    # naming an option show pose does not have: a bone the skeleton lacks is nothing to leave out.
    lacking = ("lfingers", "rfingers", "lthumb", "rthumb", "ltoes", "rtoes")
    text = _without(CMU_ASF, lacking)
    skeleton = read_asf(_asf(tmp_path, text, "vicon.asf"))
    assert read_asf(data.CMU / "86.asf").bones.keys() - skeleton.bones.keys() == set(lacking)
    result = run_primctl("model", "from-asf", tmp_path / "vicon.asf", "-o", tmp_path / "vicon.urdf",
                         "--markers", tmp_path / "vicon.toml", "--marker-set", "cmu41")
    assert "48 joints + a 6-DoF floating base = 54 DoF" in result.stderr and "fixed:" not in result.stderr, \
        result.stderr
    amc = tmp_path / "vicon.amc"
    amc.write_text("".join(line for line in first_frames(data.recording("86_01"), 130).splitlines(keepends=True)
                           if line.split()[:1] not in ([b] for b in lacking)))
    result = run_primctl("show", "pose", f"{amc}@120", "-o", tmp_path / "pose.png")
    assert (tmp_path / "pose.png").exists() and "warning" not in result.stderr, result.stderr


def test_a_skeleton_that_says_radians_but_holds_degrees_is_warned_of_naming_the_angle_line(tmp_path):
    # `angle rad` over CMU's degrees was read without a word: lfemur's axis 0 0 20 became 20 radians (1146 degrees)
    # and its limits (-160 20) radians, every joint of the model in effect free, its frames turned at random.
    from primctl.mocap.errors import InputWarning
    said = _asf(tmp_path, CMU_ASF.replace("angle deg", "angle rad"), "said.asf")
    line = _line_of(CMU_ASF, "angle deg")
    with pytest.warns(InputWarning, match=rf"said\.asf:{line}: the skeleton says its angles are radians, but "
                                          r"\d+ of its axis angles and limits are beyond a turn "
                                          r"\(bone lfemur's axis 0 0 20\)"):
        read_asf(said)
    result = run_primctl("model", "from-asf", said, "-o", tmp_path / "said.urdf")
    assert f"said.asf:{line}: the skeleton says its angles are radians" in result.stderr, result.stderr
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error", InputWarning)  # a skeleton that is in radians is not warned of
        read_asf(_asf(tmp_path, asf_in_radians(CMU_ASF), "radians.asf"))
        read_asf(_asf(tmp_path, CMU_ASF, "degrees.asf"))
