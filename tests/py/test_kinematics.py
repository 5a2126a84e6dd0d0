"""Body model, forward kinematics and marker IK on real CMU frames."""

import subprocess
import sys

import numpy as np
import pytest

from primctl import _core, data
from primctl.kinematics.asf_urdf import count_dofs, skeleton_to_urdf
from primctl.kinematics.body import Configurations, body_from_skeleton, default_body, forward, motion_configurations
from primctl.kinematics.rotations import euler
from primctl.kinematics.virtual import Imperfections, virtual_markers
from primctl.mocap import read_amc, read_asf


@pytest.fixture(scope="module")
def skeleton(cmu):
    return read_asf(cmu / "86.asf")


@pytest.fixture(scope="module")
def body():
    return default_body()


@pytest.fixture(scope="module")
def walk(cmu, body, skeleton):
    motion = read_amc(cmu / "86_01.amc.gz")
    return motion, motion_configurations(motion, body, skeleton)


def asf_bone_ends(skeleton, frame_values: dict) -> dict:
    """The Acclaim definition, written out independently of the URDF: bone ends in world coordinates (metres)
    for one AMC frame given as {joint: [values in the ASF dof order]}."""
    unit = 0.0254 / skeleton.length_scale

    def axis_matrix(bone):
        if bone == "root":
            return euler(np.deg2rad(skeleton.root_orientation), skeleton.root_axis_order)
        b = skeleton.bones[bone]
        return euler(np.deg2rad(b.axis), b.axis_order)

    def motion_matrix(bone):
        values = dict(zip(skeleton.dof_names(bone), frame_values.get(bone, [])))
        angles = [np.deg2rad(values.get(a, 0.0)) for a in ("rx", "ry", "rz")]
        return euler(angles, "XYZ")

    root = frame_values["root"]
    root_values = dict(zip(skeleton.root_order, root))
    C = axis_matrix("root")
    matrices = {"root": C @ motion_matrix("root") @ C.T}
    ends = {"root": np.array([root_values["tx"], root_values["ty"], root_values["tz"]]) * unit}
    def visit(node):
        for child in skeleton.children.get(node, []):
            Cb = axis_matrix(child)
            matrices[child] = matrices[node] @ Cb @ motion_matrix(child) @ Cb.T
            b = skeleton.bones[child]
            ends[child] = ends[node] + b.length * unit * (matrices[child] @ b.direction)
            visit(child)

    visit("root")
    return ends


def test_urdf_of_subject_86_passes_check_urdf_and_has_at_least_40_dofs(tmp_path, skeleton):
    path = tmp_path / "86.urdf"
    path.write_text(skeleton_to_urdf(skeleton))
    result = subprocess.run(["check_urdf", str(path)], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Successfully Parsed XML" in result.stdout
    assert count_dofs(skeleton) == 48 and count_dofs(skeleton) + 6 >= 40
    assert count_dofs(skeleton, ()) == 56  # the full model: 56 + the 6-DoF base = 62 AMC channels


def test_a_model_name_or_skeleton_file_name_with_xml_characters_gives_a_valid_urdf(tmp_path):
    # `model from-asf 86.asf --name 'Subject "86"'` wrote <robot name="Subject "86""> (exit 0), which urdfdom then
    # refused ("not a valid URDF") wherever the model was used; a skeleton file named with "--" broke the comment.
    import shutil

    from conftest import run_primctl
    from primctl.kinematics.body import load_body

    asf = tmp_path / "take--2.asf"
    shutil.copy(data.CMU / "86.asf", asf)
    for name in ('Subject "86" <b>', None):
        out = tmp_path / "model.urdf"
        run_primctl("model", "from-asf", asf, "-o", out, *(["--name", name] if name else []))
        result = subprocess.run(["check_urdf", str(out)], capture_output=True, text=True)
        assert result.returncode == 0, result.stdout + result.stderr
        assert load_body(str(out)).model.name == (name or "take--2")


def test_forward_kinematics_matches_the_asf_definition_on_real_frames(cmu, skeleton):
    motion = read_amc(cmu / "86_01.amc.gz")
    full = body_from_skeleton(skeleton, excluded_bones=())  # every DoF, so every AMC value counts
    configurations = motion_configurations(motion, full, skeleton)
    frames, _ = forward(full, configurations)
    links = list(full.model.link_names)
    for i in (0, 700, 1500, 2600, 4000):
        values, k = {}, 0
        for joint, width in zip(motion.joints, motion.joint_widths):
            values[joint] = motion.frames[i, k:k + width]
            k += width
        ends = asf_bone_ends(skeleton, values)
        for bone, end in ends.items():
            if bone == "root":
                np.testing.assert_allclose(frames[i, links.index("root"), :3, 3], end, atol=1e-9)
                continue
            # A bone's end is where its children start; leaves have an explicit end link.
            children = skeleton.children.get(bone)
            where = links.index(children[0]) if children else links.index(f"{bone}_end")
            np.testing.assert_allclose(frames[i, where, :3, 3], end, atol=1e-9, err_msg=f"frame {i} {bone}")


def test_marker_jacobian_matches_finite_differences(body):
    rng = np.random.default_rng(3)
    state = body.model.neutral()
    state.joints = np.clip(rng.uniform(-0.4, 0.4, len(body.joint_names)), body.model.lower_limits,
                           body.model.upper_limits)
    state.base_position = np.array([0.2, 0.9, -0.1])
    state.base_rotation = euler([0.4, -1.2, 2.0])
    ik = _core.MarkerIk(body.model)
    analytic = np.array(ik.jacobian(state))

    def markers(position, rotation, joints):
        c = Configurations(position[None], rotation[None], joints[None])
        return forward(body, c)[1][0].ravel()

    h = 1e-6
    numeric = np.zeros_like(analytic)
    base = markers(state.base_position, state.base_rotation, state.joints)
    for k in range(3):
        d = np.eye(3)[k] * h
        numeric[:, k] = (markers(state.base_position + d, state.base_rotation, state.joints) - base) / h
        turn = euler(d, "XYZ")
        numeric[:, 3 + k] = (markers(state.base_position, state.base_rotation @ turn, state.joints) - base) / h
    for j in range(len(state.joints)):
        q = state.joints.copy()
        q[j] += h
        numeric[:, 6 + j] = (markers(state.base_position, state.base_rotation, q) - base) / h
    np.testing.assert_allclose(analytic, numeric, atol=2e-6)


def _solve(body, stream, settings=None):
    ik = _core.MarkerIk(body.model, settings or _core.IkSettings())
    state = body.model.neutral()
    assert ik.initialize(np.nan_to_num(stream.positions[0], nan=np.nan), state)
    for _ in range(5):
        ik.solve(stream.positions[0], state)
    return ik.solve_sequence(stream.positions, state)


def _slice(c, n):
    return Configurations(c.base_positions[:n], c.base_rotations[:n], c.joints[:n])


OBSERVABLE_JOINT_ERROR_DEG = 1.0  # median over joints the markers pin down


def test_ik_recovers_real_frames_from_noise_free_markers(body, walk):
    _, configurations = walk
    stream = virtual_markers(body, _slice(configurations, 600), 120.0)
    out = _solve(body, stream)
    assert np.all(out["status"] == int(_core.IkStatus.converged))
    assert np.max(out["rms"]) < 1e-3  # marker RMS below 1 mm in every frame
    error = np.degrees(np.abs(out["joints"] - stream.truth.joints))
    # The legs, arms and spine are pinned down by markers; the split of a head turn between the three neck
    # joints and the hands' small angles are not, and are reported separately.
    names = body.joint_names
    pinned = [j for j, n in enumerate(names) if not n.startswith(("lowerneck", "upperneck", "head", "lhand", "rhand"))]
    assert np.median(error[:, pinned]) < 0.05
    assert np.percentile(error[:, pinned], 99) < OBSERVABLE_JOINT_ERROR_DEG * 5


def test_ik_with_5_mm_noise_stays_near_the_noise_level(body, walk):
    _, configurations = walk
    stream = virtual_markers(body, _slice(configurations, 400), 120.0, Imperfections(noise_mm=5.0, seed=4))
    out = _solve(body, stream)
    noise_rms = 5e-3 * np.sqrt(3)  # expected distance of a noisy marker from its true place
    assert 0.4 * noise_rms < np.median(out["rms"]) < 1.2 * noise_rms


def test_ik_with_30_percent_occlusion_converges_and_stays_bounded(body, walk):
    _, configurations = walk
    stream = virtual_markers(body, _slice(configurations, 600), 120.0,
                             Imperfections(dropout=0.3, occlusion_frames=12, seed=5))
    assert 0.2 < 1 - stream.visible.mean() < 0.4
    out = _solve(body, stream)
    assert np.all(out["status"] == int(_core.IkStatus.converged))
    assert np.max(out["rms"]) < 2e-3
    # the estimated body stays where the true one is: every marker, occluded or not, within a few centimetres
    _, predicted = forward(body, Configurations(out["base_positions"], out["base_rotations"], out["joints"]))
    _, true_markers = forward(body, stream.truth)
    assert np.percentile(np.linalg.norm(predicted - true_markers, axis=2), 99) < 0.05


def test_frame_without_markers_returns_a_status_and_keeps_the_state(body, walk):
    _, configurations = walk
    stream = virtual_markers(body, _slice(configurations, 3), 120.0)
    ik = _core.MarkerIk(body.model)
    state = body.model.neutral()
    ik.initialize(stream.positions[0], state)
    ik.solve(stream.positions[0], state)
    before = np.array(state.joints), np.array(state.base_position)
    result = ik.solve(np.full((len(body.marker_names), 3), np.nan), state)
    assert result.status == _core.IkStatus.too_few_markers and result.markers_used == 0
    np.testing.assert_array_equal(state.joints, before[0])
    np.testing.assert_array_equal(state.base_position, before[1])


def test_marker_errors_kept_from_one_solve_are_not_rewritten_by_the_next(body, walk):
    """MarkerIk.marker_errors is the errors of the solve it was read after: an array kept per frame (a list of
    them) must not turn into the last frame's."""
    _, configurations = walk
    stream = virtual_markers(body, _slice(configurations, 2), 120.0, Imperfections(noise_mm=5.0, seed=3))
    ik = _core.MarkerIk(body.model)
    state = body.model.neutral()
    ik.initialize(stream.positions[0], state)
    ik.solve(stream.positions[0], state)
    kept = ik.marker_errors
    first = np.array(kept)
    hidden = stream.positions[1].copy()
    hidden[:4] = np.nan  # the next solve leaves these out: NaN errors there
    ik.solve(hidden, state)
    assert np.isnan(ik.marker_errors[:4]).all() and np.isfinite(first[:4]).all()
    np.testing.assert_array_equal(kept, first)


def test_a_marker_set_changed_after_the_ik_was_made_is_not_the_iks(body):
    """The IK keeps the marker set its model had when it was made: setting another on the model after used to
    have it write past its buffers (the process died at exit) and solve frames of the wrong size."""
    model = _core.BodyModel.from_urdf_file(body.source)
    model.set_markers(body.model.markers[:10])
    ik = _core.MarkerIk(model)
    model.set_markers(body.model.markers)
    state = model.neutral()
    with pytest.raises(ValueError, match="markers: got 34 rows, the marker set has 10"):
        ik.solve(np.zeros((34, 3)), state)
    assert ik.solve(np.zeros((10, 3)), state).markers_used == 10


def test_lying_and_upside_down_poses_converge(body, walk):
    """The base rotation is a matrix updated by rotation vectors: no Euler angle can lock."""
    _, configurations = walk
    c = _slice(configurations, 60)
    for turn in (euler([np.pi / 2, 0, 0]), euler([0, 0, np.pi]), euler([np.pi / 2, np.pi / 2, 0])):
        rotated = Configurations(c.base_positions @ turn.T, np.einsum("ij,njk->nik", turn, c.base_rotations), c.joints)
        out = _solve(body, virtual_markers(body, rotated, 120.0))
        assert np.max(out["rms"]) < 1e-3


def test_wrong_marker_count_is_refused(body):
    ik = _core.MarkerIk(body.model)
    with pytest.raises(ValueError, match="markers: got 5 rows, the marker set has 34"):
        ik.solve(np.zeros((5, 3)), body.model.neutral())


def test_marker_on_an_unknown_link_is_refused(body):
    model = _core.BodyModel.from_urdf_file(body.source)
    with pytest.raises(ValueError, match="marker 'X' is on link 'nowhere'"):
        model.set_markers([_core.Marker("X", "nowhere", np.zeros(3))])


def test_broken_urdf_is_refused_with_its_name(tmp_path):
    path = tmp_path / "broken.urdf"
    path.write_text("<robot name='x'><link name='a'/><joint name='j' type='revolute'><parent link='a'/>")
    with pytest.raises(ValueError, match="broken.urdf: not a valid URDF"):
        _core.BodyModel.from_urdf_file(str(path))


def test_any_urdf_works_a_small_arm(tmp_path):
    urdf = """<robot name="arm">
      <link name="base"/><link name="upper"/><link name="lower"/>
      <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/>
        <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
      <joint name="elbow" type="revolute"><parent link="upper"/><child link="lower"/>
        <origin xyz="0 0 0.3" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
    </robot>"""
    model = _core.BodyModel.from_urdf(urdf, "arm.urdf")
    assert list(model.joint_names) == ["shoulder", "elbow"]
    model.set_markers([_core.Marker("hand", "lower", np.array([0, 0, 0.25])),
                       _core.Marker("elbow", "upper", np.array([0.02, 0, 0.3])),
                       _core.Marker("base1", "base", np.array([0.1, 0, 0])),
                       _core.Marker("base2", "base", np.array([0, 0.1, 0])),
                       _core.Marker("base3", "base", np.array([0, 0, 0.05]))])
    c = model.neutral()
    c.joints = np.array([0.5, -0.7])
    _, markers = _core.forward_kinematics(model, np.zeros((1, 3)), np.eye(3)[None], c.joints[None])
    # shoulder at z = 0.1, upper arm 0.3 long turned by 0.5 about y: the elbow joint is at
    expected_elbow = np.array([0.3 * np.sin(0.5), 0, 0.1 + 0.3 * np.cos(0.5)])
    hand = expected_elbow + 0.25 * np.array([np.sin(-0.2), 0, np.cos(-0.2)])
    np.testing.assert_allclose(markers[0, 0], hand, atol=1e-12)
    settings = _core.IkSettings()
    settings.absolute_tolerance, settings.tolerance = 1e-9, 1e-12
    ik = _core.MarkerIk(model, settings)
    state = model.neutral()
    result = ik.solve(markers[0], state)
    assert result.rms < 1e-7
    np.testing.assert_allclose(state.joints, c.joints, atol=1e-5)


@pytest.mark.parametrize("link", [-1, 64, 10 ** 7, 2 ** 31 - 1, -2 ** 31])
def test_a_link_index_outside_the_model_is_refused_not_read_past_its_links(link):
    # BodyModel.parent_link read its vector at any index given: 10^7 or -2^31 ended Python with SIGSEGV.
    code = ("import sys\nfrom primctl import _core\nfrom primctl.kinematics.body import default_body\n"
            "model = default_body().model\n"
            f"try:\n    model.parent_link({link})\nexcept _core.CoreError as error:\n    print(error)\n"
            "    sys.exit(0)\nsys.exit(1)\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, (result.returncode, result.stderr)
    assert f"link {link} is not a link of model 'cmu86' (0..63)" in result.stdout, result.stdout
