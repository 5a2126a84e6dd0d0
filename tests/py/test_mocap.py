import gzip

import numpy as np
import pytest
from amc_pieces import asf_in_radians, first_frames

from primctl.mocap import MocapFormatError, read_amc, read_asf


def test_reads_bundled_recordings_with_their_frame_counts(cmu):
    for name, frames in [("86_01", 4579), ("86_09", 4794), ("13_29", 4592), ("13_30", 2465)]:
        motion = read_amc(cmu / f"{name}.amc.gz")
        assert len(motion) == frames
        assert motion.frames.shape == (frames, 62)
        assert np.isfinite(motion.frames).all()
        assert motion.joints[0] == "root" and motion.joint_widths[0] == 6


def test_asf_beside_the_amc_names_the_dofs(cmu):
    motion = read_amc(cmu / "86_01.amc.gz")
    assert motion.skeleton is not None
    assert motion.channel_names[:6] == ["root.tx", "root.ty", "root.tz", "root.rx", "root.ry", "root.rz"]
    assert "lfemur.rz" in motion.channel_names and "rtibia.rx" in motion.channel_names
    # first frame of the file, as printed in it
    assert motion.frames[0, :3] == pytest.approx([17.3866, 18.0959, 0.17894])


def test_amc_without_skeleton_is_still_a_stream(cmu):
    motion = read_amc(cmu / "13_29.amc.gz")
    assert motion.skeleton is None
    assert motion.channel_names[:2] == ["root.0", "root.1"]
    assert sum(motion.joint_widths) == 62


def test_asf_limits_and_hierarchy(cmu):
    skeleton = read_asf(cmu / "86.asf")
    assert skeleton.length_scale == pytest.approx(0.45)
    assert skeleton.bones["ltibia"].dofs == ["rx"]
    assert skeleton.bones["ltibia"].limits == [(-10.0, 170.0)]
    assert skeleton.bones["lfemur"].limits[0] == (-160.0, 20.0)
    assert skeleton.parent_of()["ltibia"] == "lfemur"
    assert len(skeleton.bones) == 30


def _write(tmp_path, name, text, crlf=False):
    path = tmp_path / name
    data = text.replace("\n", "\r\n") if crlf else text
    path.write_bytes(data.encode())
    return path


GOOD = ":FULLY-SPECIFIED\n:DEGREES\n1\nroot 1 2 3 4 5 6\nlhumerus 1 2 3\n2\nroot 1 2 3 4 5 7\nlhumerus 1 2 4\n"
THIRD = "3\nroot 1 2 3 4 5 8\nlhumerus 1 2 5\n"  # a frame after a broken one: the break is not a truncated end


def test_crlf_and_gzip_read_the_same(tmp_path):
    plain = read_amc(_write(tmp_path, "a.amc", GOOD), find_asf=False)
    crlf = read_amc(_write(tmp_path, "b.amc", GOOD, crlf=True), find_asf=False)
    zipped = tmp_path / "c.amc.gz"
    zipped.write_bytes(gzip.compress(GOOD.encode()))
    packed = read_amc(zipped, find_asf=False)
    for other in (crlf, packed):
        np.testing.assert_array_equal(other.frames, plain.frames)
    assert plain.frames.shape == (2, 9)
    assert plain.channel_names[6:] == ["lhumerus.0", "lhumerus.1", "lhumerus.2"]



def test_a_file_starting_with_a_utf8_byte_order_mark_reads_as_without(tmp_path):
    # Windows editors and `encoding="utf-8-sig"` writers start a text file with a BOM: the AMC was refused
    # ("'\ufeff#!OML:ASF ...' before the first frame number"), a TRC file as not starting with PathFileType.
    plain = read_amc(_write(tmp_path, "a.amc", GOOD), find_asf=False)
    marked = tmp_path / "bom.amc"
    marked.write_bytes(b"\xef\xbb\xbf" + GOOD.encode())
    np.testing.assert_array_equal(read_amc(marked, find_asf=False).frames, plain.frames)

def _peak_reading(path) -> tuple[int, object]:
    """The most memory Python held while read_amc read `path`, and what it read."""
    import tracemalloc
    read_amc(path, find_asf=False)  # (imports and caches settled before measuring)
    tracemalloc.start()
    try:
        motion = read_amc(path, find_asf=False)
        return tracemalloc.get_traced_memory()[1], motion
    finally:
        tracemalloc.stop()


def test_an_amc_file_is_read_a_line_at_a_time(tmp_path, cmu):
    # The reader held the whole file (its bytes, reserved up to the 2 GiB limit, then every line as a string,
    # several times the frames' size) before parsing. Now it holds a line at a time: its memory is the frames'
    # (the values as parsed, then the array made of them and the checks over it), whatever the file's text.
    text = first_frames(cmu / "86_01.amc.gz", 3000)
    plain, padded = tmp_path / "plain.amc", tmp_path / "padded.amc"
    plain.write_text(text)
    padded.write_text("".join(line + " " * 300 + "\n" for line in text.splitlines()))  # 10 times the text
    peak, motion = _peak_reading(plain)
    padded_peak, padded_motion = _peak_reading(padded)
    np.testing.assert_array_equal(padded_motion.frames, motion.frames)
    assert len(motion) == 3000
    frames = motion.frames.nbytes
    assert peak < 4.5 * frames + 256 * 1024, (peak, frames, plain.stat().st_size)
    assert padded_peak < peak + 256 * 1024, (padded_peak, peak, padded.stat().st_size)


@pytest.mark.parametrize("text, line, needle", [
    (GOOD.replace("lhumerus 1 2 4", "lhumerus 1 2") + THIRD, 8, "joint 'lhumerus' has 2 values"),
    (GOOD.replace("lhumerus 1 2 4", "lhumerus 1 x 4"), 8, "a value is not a number"),
    (GOOD.replace("2\nroot", "3\nroot"), 6, "frame number 3, expected 2"),
    (GOOD.replace("root 1 2 3 4 5 7", "lhumerus 1 2 3 4 5 7"), 7, "expected joint 'root', got 'lhumerus'"),
    (GOOD.rsplit("lhumerus", 1)[0] + THIRD, 8, "ends after 1 of 2 joints; 'lhumerus' is missing"),
])
def test_malformed_amc_names_file_and_line(tmp_path, text, line, needle):
    path = _write(tmp_path, "bad.amc", text, crlf=True)
    with pytest.raises(MocapFormatError) as error:
        read_amc(path, find_asf=False)
    assert f"{path}:{line}:" in str(error.value)
    assert needle in str(error.value)


def test_missing_file_is_named(tmp_path):
    with pytest.raises(MocapFormatError, match="nothere.amc: cannot read"):
        read_amc(tmp_path / "nothere.amc")


def test_amc_that_does_not_fit_its_skeleton_is_refused(tmp_path, cmu):
    path = _write(tmp_path, "x.amc", GOOD.replace("lhumerus 1 2 3\n", "lhumerus 1 2\n").replace(
        "lhumerus 1 2 4", "lhumerus 1 2"))
    with pytest.raises(MocapFormatError, match="joint 'lhumerus' has 2 values per frame but .*86.asf gives it 3"):
        read_amc(path, skeleton=cmu / "86.asf")


def _in_radians(cmu, folder, frames: int, header: bool = True, asf_unit: str = "rad"):
    """The first `frames` frames of 86_01 with every angle in radians (the root's position as it is), under an
    AMC header `:RADIANS` (or none), beside its skeleton with `:units angle` asf_unit; and the same in degrees."""
    folder.mkdir()
    degrees = first_frames(cmu / "86_01.amc.gz", frames)
    out = []
    for line in degrees.splitlines():
        words = line.split()
        if line.strip() == ":DEGREES":
            if header:
                out.append(":RADIANS")
            continue
        if words and not line.startswith((":", "#")) and not words[0].isdigit():
            values = [float(v) for v in words[1:]]
            first = 3 if words[0] == "root" else 0
            values = values[:first] + [float(np.deg2rad(v)) for v in values[first:]]
            line = words[0] + " " + " ".join(repr(v) for v in values)
        out.append(line)
    (folder / "86_01.amc").write_text("\n".join(out) + "\n")
    asf = (cmu / "86.asf").read_text()
    asf = asf_in_radians(asf) if asf_unit == "rad" else asf.replace("angle deg", f"angle {asf_unit}")
    (folder / "86_01.asf").write_text(asf)
    (folder / "deg.amc").write_text(degrees)
    return folder / "86_01.amc", folder / "deg.amc"


@pytest.mark.parametrize("header", [True, False])
def test_an_amc_in_radians_reads_as_degrees(tmp_path, cmu, header):
    # Angles in radians (the header's :RADIANS, or without one its skeleton's `:units angle rad`) were read as
    # degrees: the learned primitives had every radius 0 and generate wrote radians labelled degrees.
    radians, degrees = _in_radians(cmu, tmp_path / "r", 20, header=header)
    read = read_amc(radians)
    reference = read_amc(degrees, skeleton=cmu / "86.asf")
    assert read.file_radians is (True if header else None)
    np.testing.assert_allclose(read.frames, reference.frames, rtol=1e-9, atol=1e-9)
    assert read.frames[0, :3] == pytest.approx([17.3866, 18.0959, 0.17894])  # the position is not an angle


@pytest.mark.parametrize("first, second", [(":DEGREES", ":RADIANS"), (":RADIANS", ":DEGREES")])
def test_an_amc_header_that_says_both_units_is_refused(tmp_path, first, second):
    # Read before, the last unit line deciding.
    path = _write(tmp_path, "both.amc", GOOD.replace(":DEGREES\n", f"{first}\n{second}\n"), crlf=True)
    with pytest.raises(MocapFormatError) as error:
        read_amc(path, find_asf=False)
    assert f"{path}:3: {second}, but line 2 says {first}" in str(error.value)
    twice = read_amc(_write(tmp_path, "twice.amc", GOOD.replace(":DEGREES\n", ":DEGREES\n:DEGREES\n")),
                     find_asf=False)
    assert twice.file_radians is False and twice.frames[1, 8] == 4


def test_an_amc_header_speaks_for_its_values_whatever_its_skeletons_unit(tmp_path, cmu):
    # The header says what the AMC's values are, the skeleton's `:units angle` what its own are (axes, limits):
    # an AMC in radians beside a skeleton in degrees is read into degrees, not refused.
    radians, degrees = _in_radians(cmu, tmp_path / "r", 5, header=True, asf_unit="deg")
    read = read_amc(radians)
    np.testing.assert_allclose(read.frames, read_amc(degrees, skeleton=cmu / "86.asf").frames, rtol=1e-9, atol=1e-9)


