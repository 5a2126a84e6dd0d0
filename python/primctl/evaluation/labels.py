"""Human ground truth for recordings: behaviour-level segments with acceptable boundary windows.

Two formats (see data/cmu/README.md): ACA/HACA segment files (`86.segments.txt`, blocks `subject trial` then
`label a b c`, 1-based inclusive ends) and per-12-frame label files (`13_29.labels12.txt`; a file of another name
is told by its content). A CMU trial is one name however its numbers are written (`86_1` is `86_01`: cmu_trial).
"""

from __future__ import annotations

import dataclasses
import os
import re

import numpy as np

from primctl.mocap.errors import MocapFormatError
from primctl.mocap.textfile import checked_name, read_lines
from primctl.printable import shown

LABELS12_NAMES = {1: "JumpJack", 2: "Jog", 3: "Squat", 4: "KneeRaise", 5: "ArmCircle", 6: "Twist",
                  7: "SideReach", 8: "Box", 9: "UpDown", 10: "ToeTouchOneHand", 11: "SideBend",
                  12: "ToeTouchTwoHands"}


@dataclasses.dataclass
class GroundTruth:
    recording: str                  # recording name, e.g. "86_01"
    frame_count: int                # frames covered by the labels
    labels: list[str]               # one per segment
    starts: np.ndarray              # segment starts (0-based), starts[0] == 0
    boundary_windows: np.ndarray    # (k, 2) inclusive [low, high] of acceptable positions of each boundary
    path: str = ""
    line: int = 0                   # the line its labels begin on in a segment file (0: the whole file)

    def frame_labels(self, frame_count: int | None = None) -> np.ndarray:
        """Label of every frame (object array); frames past the labels get None."""
        n = self.frame_count if frame_count is None else frame_count
        out = np.full(n, None, dtype=object)
        ends = list(self.starts[1:]) + [self.frame_count]
        for label, start, end in zip(self.labels, self.starts, ends):
            out[start:min(end, n)] = label
        return out

    @property
    def boundaries(self) -> np.ndarray:
        return self.starts[1:]

    def at_rate(self, factor: float) -> "GroundTruth":
        """The labels of the same recording at `factor` times their frame rate (labels of a 120 Hz take for its
        24 Hz copy: 0.2): starts and frame count rounded to the nearest frame, each boundary's window widened to
        the frames around its ends."""
        if factor == 1:
            return self
        starts = np.round(self.starts * factor).astype(np.int64)
        windows = np.stack([np.floor(self.boundary_windows[:, 0] * factor),
                            np.ceil(self.boundary_windows[:, 1] * factor)], axis=1).astype(np.int64).reshape(-1, 2)
        return dataclasses.replace(self, frame_count=max(1, int(round(self.frame_count * factor))), starts=starts,
                                   boundary_windows=windows)


def _is_count(word: str) -> bool:
    """A plain decimal integer of sane size (not '²', not 5000 digits)."""
    return word.isascii() and word.isdigit() and len(word) <= 18


def read_segment_labels(path: str | os.PathLike) -> list[GroundTruth]:
    path = os.fspath(path)
    blocks: list[list[tuple[int, str]]] = [[]]
    for number, line in enumerate(read_lines(path), start=1):
        if line.strip():
            blocks[-1].append((number, line.strip()))
        elif blocks[-1]:
            blocks.append([])
    truths = []
    for block in blocks:
        if not block:
            continue
        number, head = block[0]
        words = head.split()
        if len(words) != 2 or not all(_is_count(w) for w in words):
            raise MocapFormatError(path, number, f"a block starts with 'subject trial', got '{shown(head, 60)}'")
        recording = cmu_trial(f"{int(words[0])}_{int(words[1])}")
        labels, ends, windows = [], [], []
        for number, line in block[1:]:
            parts = line.split()
            if len(parts) != 4:
                raise MocapFormatError(path, number, f"a segment line is 'label a b c', got '{shown(line, 60)}'")
            try:
                if not all(_is_count(p.lstrip("-")) for p in parts[1:]):
                    raise ValueError
                a, b, c = (int(p) for p in parts[1:])
            except ValueError:
                raise MocapFormatError(path, number,
                                       f"a, b, c must be frame numbers, got '{shown(line, 60)}'") from None
            if min(a, b, c) < 1:
                raise MocapFormatError(path, number, f"frames are counted from 1 in a segment file, got {a} {b} {c}")
            if not a <= b <= c:
                raise MocapFormatError(path, number, f"needs a <= b <= c, got {a} {b} {c}")
            if ends and b <= ends[-1]:
                raise MocapFormatError(path, number, f"segment end {b} is not after the previous one {ends[-1]}")
            labels.append(checked_name(path, number, parts[0], "label"))
            ends.append(b)
            windows.append((a, c))
        if not labels:
            raise MocapFormatError(path, number, f"block {recording} has no segments")
        # A segment ending at 1-based frame b is followed by one starting at 0-based frame b.
        starts = np.array([0] + ends[:-1], dtype=np.int64)
        truths.append(GroundTruth(recording=recording, frame_count=ends[-1], labels=labels, starts=starts,
                                  boundary_windows=np.array(windows[:-1], dtype=np.int64).reshape(-1, 2),
                                  path=path, line=block[0][0]))
    if not truths:
        raise MocapFormatError(path, None, "no labels in it (blocks of 'subject trial', then 'label a b c' lines)")
    return truths


def read_labels12(path: str | os.PathLike, block: int = 12) -> GroundTruth:
    path = os.fspath(path)
    ids = []
    for number, line in enumerate(read_lines(path), start=1):
        for word in line.split():
            if not _is_count(word.lstrip("-")):
                raise MocapFormatError(path, number, f"labels are integers, got '{shown(word, 30)}'")
            ids.append(int(word))
    if not ids:
        raise MocapFormatError(path, None, "no labels")
    per_frame = np.repeat(np.array(ids), block)
    change = np.flatnonzero(per_frame[1:] != per_frame[:-1]) + 1
    starts = np.concatenate([[0], change]).astype(np.int64)
    labels = [LABELS12_NAMES.get(int(per_frame[s]), str(int(per_frame[s]))) for s in starts]
    recording = _labels12_recording(os.path.basename(path))
    return GroundTruth(recording=recording, frame_count=len(per_frame), labels=labels, starts=starts,
                       boundary_windows=np.stack([change, change], axis=1).astype(np.int64).reshape(-1, 2),
                       path=path)


def _labels12_recording(file_name: str) -> str:
    """The recording a per-12-frame label file labels, by its name: '13_29.labels12.txt', '13_29 labels.txt' and
    '13_29.txt' label 13_29 (a CMU trial's name at its start); another name up to its first '.'."""
    trial = re.match(r"(\d+)_(\d+)(?![0-9])", file_name)
    return cmu_trial(trial.group(0)) if trial else file_name.split(".")[0]


def _is_segment_file(lines: list[str]) -> bool:
    """Whether a file of integers only is laid out as a segment file: blocks of a 'subject trial' line, then
    lines of four ('label a b c', the labels numbers)."""
    blocks, head = 0, True
    for line in lines:
        words = line.split()
        if not words:
            head = True
            continue
        if len(words) != (2 if head else 4):
            return False
        blocks += head
        head = False
    return blocks > 0


def read_ground_truth(path: str | os.PathLike) -> list[GroundTruth]:
    """Either format: a file named …labels12.txt (any case) is per-12-frame labels, one named …segments.txt a
    segment file; another name is told by its content (a labels12 file holds only integers, not laid out as a
    segment file's blocks)."""
    path = os.fspath(path)
    if re.search(r"labels\d*\.txt$", os.path.basename(path), re.IGNORECASE):
        return [read_labels12(path)]
    if re.search(r"segments\.txt$", os.path.basename(path), re.IGNORECASE):
        return read_segment_labels(path)
    lines = read_lines(path)
    if all(_is_count(word.lstrip("-")) for line in lines for word in line.split()) and not _is_segment_file(lines):
        return [read_labels12(path)]
    return read_segment_labels(path)


def cmu_trial(name: str) -> str:
    """A CMU trial's name written one way, 'subject_trial' with two digits at least each: '86_1' -> '86_01' (the
    segment files' 'subject trial' blocks are numbers); any other name as it is."""
    trial = re.fullmatch(r"(\d+)_(\d+)", name)
    return f"{int(trial.group(1)):02d}_{int(trial.group(2)):02d}" if trial else name


def recording_name(source: str) -> str:
    """'…/86_01.amc.gz' -> '86_01' (and '86_1.amc' too: cmu_trial)."""
    return cmu_trial(os.path.basename(source).split(".")[0])
