"""Trials of other CMU subjects learned into one knowledge base, as a researcher brings them: each subject has its
own ASF, whose bones may list their degrees of freedom in another order or lack one, and its AMC files list the
values in its ASF's order. A stream's channels are taken by name (joint and degree of freedom) into the knowledge
base's order; one whose channels are not the knowledge base's by name, or whose bones turn their angles in
another order (another `dof` line order: other angles under the same names), is refused, naming where they differ,
and so are two such recordings in one `learn` without a knowledge base (they would share one tree)."""

from __future__ import annotations

import gzip
import hashlib
import re
import shutil

import pytest

from conftest import run_primctl
from primctl import data

FRAMES = 700


def _frames(name: str, count: int = FRAMES) -> tuple[list[str], list[list[list[str]]]]:
    """(header lines, frames as [joint, values...] rows) of the first `count` frames of a bundled recording."""
    with gzip.open(data.recording(name), "rt") as handle:
        lines = handle.read().splitlines()
    header, frames = [], []
    for line in lines:
        words = line.split()
        if len(words) == 1 and words[0].isdigit():
            if len(frames) == count:
                break
            frames.append([])
        elif not frames:
            header.append(line)
        else:
            frames[-1].append(words)
    return header, frames


def write_subject(folder, subject: str, trial: str = "86_01", dof_order: str = "rx ry rz",
                  drop_clavicle_ry: bool = False, count: int = FRAMES):
    """<subject>.asf (86.asf with lfemur's dofs in `dof_order`, lclavicle without ry if asked, bones 7 % longer)
    and <subject>_01.amc, the bundled `trial` rewritten to that skeleton's order."""
    asf = (data.CMU / "86.asf").read_text()
    asf = re.sub(r"length (\d+\.\d+)", lambda m: f"length {float(m.group(1)) * 1.07:.5f}", asf)
    order = dof_order.split()
    limits = dict(zip(("rx", "ry", "rz"), ("(-160.0 20.0)", "(-70.0 70.0)", "(-60.0 70.0)")))
    old = re.search(r"dof rx ry rz\s+limits \(-160\.0 20\.0\)\s+\(-70\.0 70\.0\)\s+\(-60\.0 70\.0\)", asf)
    new = f"dof {dof_order}\r\n    limits {limits[order[0]]}\r\n" + "".join(
        f"           {limits[d]}\r\n" for d in order[1:])
    asf = asf[:old.start()] + new.rstrip() + asf[old.end():]
    if drop_clavicle_ry:
        asf = re.sub(r"(name lclavicle.*?)dof ry rz\s+limits \(.*?\)\s+(\(.*?\))", r"\1dof rz\r\n    limits \2",
                     asf, flags=re.S)
    (folder / f"{subject}.asf").write_text(asf)
    header, frames = _frames(trial, count)
    out = list(header)
    for number, frame in enumerate(frames, start=1):
        out.append(str(number))
        for words in frame:
            joint, values = words[0], words[1:]
            if joint == "lfemur":
                values = [dict(zip(("rx", "ry", "rz"), values))[d] for d in order]
            if joint == "lclavicle" and drop_clavicle_ry:
                values = values[1:]
            out.append(" ".join([joint] + values))
    path = folder / f"{subject}_01.amc"
    path.write_text("\n".join(out) + "\n")
    return path


def _digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture()
def subject86(tmp_path):
    return write_subject(tmp_path, "86")


def _segments(kb_path):
    from primctl.kb.store import open_knowledge_base

    kb = open_knowledge_base(kb_path)
    try:
        return [(r["session"], r["start"], r["end"], r["node"], r["recognized"]) for r in kb.segment_rows()], \
            kb.meta("channels")
    finally:
        kb.close()


def test_a_subject_whose_bone_lists_its_dofs_in_another_order_is_refused_naming_the_joint(tmp_path, subject86):
    # Only the joints of the channels were compared: lfemur's rz was learned as the knowledge base's rx, silently;
    # then it was refused. Then each channel was taken by its name into the knowledge base's order and learned
    # as the angle of that name: but a bone's dof line is the order it turns its angles in
    # (test_asf_rotation_orders), so lfemur's values listed rz ry rx are other angles than 86's rx ry rz under
    # the same names (tests/py/test_kb_hostile2.py). Refused, naming the bone and both orders, nothing written.
    other = write_subject(tmp_path, "88", dof_order="rz ry rx", count=3000)
    kb = tmp_path / "kb.sqlite"
    run_primctl("learn", subject86, "--kb", kb)
    before = _digest(kb)
    result = run_primctl("learn", other, "--kb", kb, check=False)
    assert result.returncode == 5, result.stderr
    assert "88_01.amc" in result.stderr and "lfemur: XYZ there, ZYX in the recording" in result.stderr, result.stderr
    assert _digest(kb) == before


def test_a_subject_without_a_dof_is_refused_naming_the_joint(tmp_path, subject86):
    other = write_subject(tmp_path, "87", drop_clavicle_ry=True)
    kb = tmp_path / "kb.sqlite"
    run_primctl("learn", subject86, "--kb", kb)
    result = run_primctl("learn", other, "--kb", kb, check=False)
    assert result.returncode == 5, result.stderr
    assert "lclavicle" in result.stderr and "87_01.amc" in result.stderr, result.stderr


def test_two_subjects_of_other_channels_in_one_learn_without_a_knowledge_base_are_refused_first(tmp_path,
                                                                                                  subject86):
    # Without --kb nothing compared them: the first was learned, then the core refused "segment 16 has 43 values
    # per frame, the tree 44" (exit 6), naming neither file.
    other = write_subject(tmp_path, "89", drop_clavicle_ry=True)
    report = tmp_path / "r.json"
    result = run_primctl("learn", subject86, other, "--report", report, check=False)
    assert result.returncode == 3, result.stderr
    assert "89_01.amc" in result.stderr and "86_01.amc" in result.stderr and "lclavicle" in result.stderr, \
        result.stderr
    assert "[1/2]" not in result.stderr and not report.exists()  # (nothing learned)
    # The same channels turned in another order (lfemur's dofs rz ry rx): other angles under the same names.
    other = write_subject(tmp_path, "89", dof_order="rz ry rx")
    result = run_primctl("learn", subject86, other, "--report", report, check=False)
    assert result.returncode == 3 and "lfemur: XYZ there, ZYX in the recording" in result.stderr, result.stderr
    assert "[1/2]" not in result.stderr and not report.exists()


def test_a_subject_of_the_same_channels_but_other_bone_lengths_learns_into_the_knowledge_base(tmp_path, subject86):
    other_folder = tmp_path / "s90"
    other_folder.mkdir()
    other = write_subject(other_folder, "90", trial="86_09")
    kb = tmp_path / "kb.sqlite"
    run_primctl("learn", subject86, "--kb", kb)
    result = run_primctl("learn", other, "--kb", kb)
    assert "learned" in result.stderr
    assert "90_01.amc: 700 frames" in run_primctl("kb", "info", kb).stdout


def test_asf_given_for_a_subject_whose_own_skeleton_lists_other_dofs_is_warned_of(tmp_path, subject86):
    # learn 86_01.amc 88_01.amc --asf 86.asf read 88_01 (88.asf beside it lists lfemur's dofs rz ry rx) with
    # 86.asf's names without a word: its lfemur.rz learned as lfemur.rx.
    folder = tmp_path / "s88"
    folder.mkdir()
    other = write_subject(folder, "88", dof_order="rz ry rx")
    result = run_primctl("learn", subject86, other, "--asf", tmp_path / "86.asf", "--report", tmp_path / "r.json")
    warnings = [line for line in result.stderr.splitlines() if line.startswith("primctl: warning:")]
    assert len(warnings) == 1, result.stderr
    assert "88_01.amc" in warnings[0] and "88.asf" in warnings[0] and "lfemur" in warnings[0], warnings
    # The skeleton of the same layout beside a file (another subject's bone lengths) is no reason to warn.
    same = tmp_path / "s90"
    same.mkdir()
    third = write_subject(same, "90", trial="86_09")
    result = run_primctl("learn", subject86, third, "--asf", tmp_path / "86.asf", "--report", tmp_path / "r.json")
    assert "warning" not in result.stderr, result.stderr
