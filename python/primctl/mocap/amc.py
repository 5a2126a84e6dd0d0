"""Acclaim AMC motion files: one joint-angle frame per time step.

An AMC file alone is a complete joint-angle stream: after the `:FULLY-SPECIFIED` / `:DEGREES` header, every
frame is its number on a line of its own, then one line per joint, `name v1 v2 ...`. The joint order and the
number of values per joint are taken from the first frame and must be the same in every frame. An ASF skeleton,
given or found beside the file (`86.asf` for `86_01.amc`), adds the names of the degrees of freedom and the
joint limits. Angles are degrees unless the header says `:RADIANS` (without a unit line, the skeleton's `:units
angle` decides: the header speaks for the AMC's values, the skeleton's unit for its own); a file in radians is
read into degrees, as every Motion's frames are. The file is read a line at a time: beyond its frames, the reader
holds a line (a gzip stream's damage is told as such where it made a line that is not an AMC's).
"""

from __future__ import annotations

import dataclasses
from array import array
import gzip
import itertools
import os
import zlib

import numpy as np

from primctl.mocap.asf import AsfSkeleton, read_asf
from primctl.mocap.errors import MocapFormatError, frames_array, warn_input
from primctl.mocap.textfile import checked_name, gzip_damage, is_number, iter_lines

CMU_FRAME_RATE = 120.0


@dataclasses.dataclass
class Motion:
    """A joint-angle stream: frames[i] is frame i (0-based) of the source file."""

    path: str
    joints: list[str]
    joint_widths: list[int]
    channel_names: list[str]  # "<joint>.<dof>" (dof from the ASF, or 0, 1, ... without one)
    frames: np.ndarray        # (n, channels) float64, angles in degrees (a file in radians is converted)
    frame_rate: float
    first_frame_number: int   # the file's own number of frames[0]
    skeleton: AsfSkeleton | None = None
    root_joint: str = "root"  # the joint that carries the global position and heading
    # What the file's own header said its angles are (AMC `:RADIANS` / `:DEGREES`): True, False, or None when it
    # said nothing (then the skeleton's `:units angle` decides, degrees without one).
    file_radians: bool | None = None
    hierarchy: object | None = None  # a BVH file's skeleton (mocap.bvh.BvhHierarchy); None for AMC
    joint_lines: dict[str, int] = dataclasses.field(default_factory=dict)  # an AMC's: each joint's line, 1st frame

    @property
    def name(self) -> str:
        base = os.path.basename(self.path)
        for suffix in (".gz", ".amc", ".bvh"):
            if base.lower().endswith(suffix):
                base = base[: -len(suffix)]
        return base

    def __len__(self) -> int:
        return self.frames.shape[0]


def find_skeleton(amc_path: str | os.PathLike) -> str | None:
    """The ASF that belongs to an AMC: same stem, or the CMU subject's: the stem without its trial number
    (`cmu_135.asf` for `cmu_135_02.amc`), or its first word (`86.asf` for `86_01.amc`), else the one its header
    names (`#!OML:ASF C:\\lab\\walk_skeleton.ASF`, as Vicon's exporters write it), beside it."""
    amc_path = os.fspath(amc_path)
    folder = os.path.dirname(amc_path)
    base = os.path.basename(amc_path).split(".")[0]
    candidates = list(dict.fromkeys([base + ".asf", base.rsplit("_", 1)[0] + ".asf", base.split("_")[0] + ".asf"]))
    named = _header_skeleton(amc_path)
    if named:
        candidates += [named, os.path.splitext(named)[0] + ".asf"]
    for candidate in candidates:
        full = os.path.join(folder, candidate)
        if os.path.isfile(full):
            return full
    return None


def _header_skeleton(amc_path: str) -> str | None:
    """The file name of the ASF an AMC's header names (`#!OML:ASF <path>`, a Windows or POSIX path), or None."""
    if not os.path.isfile(amc_path):  # (a FIFO or a device is refused where it is read, not waited on here)
        return None
    try:
        with (gzip.open(amc_path, "rb") if amc_path.lower().endswith(".gz") else open(amc_path, "rb")) as handle:
            head = handle.read(4096)
    except (OSError, EOFError, zlib.error):
        return None  # (the reader says what is wrong with the file)
    for line in head.decode("utf-8", "replace").splitlines():
        stripped = line.strip()
        if stripped.upper().startswith("#!OML:ASF"):
            name = stripped[len("#!OML:ASF"):].strip().replace("\\", "/").rsplit("/", 1)[-1]
            return name if name.lower().endswith(".asf") and name.isprintable() else None
        if stripped and not stripped.startswith(("#", ":")):
            break
    return None


def _dof_layout(skeleton: AsfSkeleton) -> dict[str, list[str]]:
    return {"root": list(skeleton.root_order), **{name: list(bone.dofs) for name, bone in skeleton.bones.items()}}


def _warn_of_another_layout_beside(path: str, skeleton: AsfSkeleton) -> None:
    """A warning where an AMC file is read with a skeleton given for it (--asf) while the one beside it, its own
    subject's, lists other degrees of freedom: its values are named by the given one, which is then wrong for a
    file written for its own (another subject's file read with the first subject's ASF)."""
    found = find_skeleton(path)
    if found is None or os.path.realpath(found) == os.path.realpath(skeleton.path):
        return
    try:
        own = read_asf(found)
    except (OSError, MocapFormatError):
        return  # (not read: the given one is what is used)
    mine, given = _dof_layout(own), _dof_layout(skeleton)
    differ = [bone for bone in dict.fromkeys(list(mine) + list(given)) if mine.get(bone) != given.get(bone)]
    if differ:
        bone = differ[0]
        warn_input(path, None, f"read with {skeleton.path}, not {found} beside it, which lists other degrees of "
                               f"freedom ({bone}: {' '.join(mine.get(bone, [])) or 'none'} there, "
                               f"{' '.join(given.get(bone, [])) or 'none'} in {os.path.basename(skeleton.path)}"
                               + (f"; {len(differ) - 1} more bones" if len(differ) > 1 else "")
                               + "): its values are named as the given skeleton says")


def _is_number_prefix(word: str) -> bool:
    """The start of a number cut short ('1.5e', '-')."""
    return all(c in "0123456789+-.eE" for c in word)


def _content_lines(path: str, total: list[int]):
    """(line number, the line stripped, whether it is the last line with content) of each line with content,
    read one at a time; total[0]: the lines read so far (all of the file's once it is through)."""
    pending = None
    for number, text in enumerate(iter_lines(path), start=1):
        total[0] = number
        stripped = text.strip()
        if not stripped:
            continue
        if pending is not None:
            yield pending[0], pending[1], False
        pending = (number, stripped)
    if pending is not None:
        yield pending[0], pending[1], True


def _is_frame_number(line: str) -> bool:
    return line.isascii() and line.isdigit()


def read_amc(path: str | os.PathLike, skeleton: AsfSkeleton | str | os.PathLike | None = None,
             frame_rate: float = CMU_FRAME_RATE, find_asf: bool = True) -> Motion:
    """Reads an AMC file (optionally .gz). `skeleton` is an AsfSkeleton or a path; with none given and
    find_asf, an ASF beside the file is used when there is one."""
    path = os.fspath(path)
    given = skeleton is not None
    if skeleton is None and find_asf:
        found = find_skeleton(path)
        skeleton = found
    if skeleton is not None and not isinstance(skeleton, AsfSkeleton):
        skeleton = read_asf(skeleton)
    if given and find_asf:
        _warn_of_another_layout_beside(path, skeleton)
    try:
        return _read_amc_lines(path, skeleton, frame_rate)
    except MocapFormatError as error:
        # (a gzip stream is checked at its end: damaged data reads as text that is not an AMC's before that)
        damage = gzip_damage(path) if error.line is not None else None
        if damage is not None:
            raise damage from None
        raise


def _read_amc_lines(path: str, skeleton: AsfSkeleton | None, frame_rate: float) -> Motion:
    """read_amc's parsing, a line at a time."""
    total_lines = [0]  # the file's lines, once they are all read
    lines = _content_lines(path, total_lines)
    declared = None  # (line, True for radians, its text) of the header's angle unit
    line = next(lines, None)
    while line is not None and line[1].startswith(("#", ":")):
        number, stripped, _ = line
        if stripped.upper() in (":RADIANS", ":DEGREES"):
            radians = stripped.upper() == ":RADIANS"
            if declared is not None and declared[1] != radians:
                raise MocapFormatError(path, number, f"{stripped}, but line {declared[0]} says "
                                       f"{declared[2]}: which is it? Keep one")
            declared = (number, radians, stripped)
        line = next(lines, None)
    if line is None:
        raise MocapFormatError(path, None, "no frames (an AMC file has a frame number, then one line per joint)")

    joints: list[str] = []
    joint_lines: dict[str, int] = {}
    widths: list[int] = []
    # Every complete frame's values, one after another (8 bytes a value: a list of floats per frame took about
    # four times that), and how many frames they are.
    flat = array("d")
    rows = 0
    frame_lines = array("q")  # the line of each row's frame number
    first_number = None
    expected_number = None
    current: list[float] | None = None
    joint_position = 0
    frame_line = 0

    def close_frame(at_line: int):
        if current is not None and joint_position != len(joints):
            missing = joints[joint_position] if joint_position < len(joints) else "?"
            raise MocapFormatError(path, at_line, f"frame {expected_number - 1} (line {frame_line}) ends after "
                                   f"{joint_position} of {len(joints)} joints; '{missing}' is missing")

    # A frame cut on the last line with content (a recording that stopped mid-write) is dropped with a warning
    # instead of refusing the whole file.
    truncated = None  # (line, what) of a last frame cut short

    for number, stripped, last in itertools.chain([line], lines):
        if _is_frame_number(stripped):
            if len(stripped) > 18:
                raise MocapFormatError(path, number, f"frame number '{stripped[:20]}...' is too large")
            frame_number = int(stripped)
            if current is None and not rows:
                first_number = frame_number
                expected_number = frame_number
            else:
                if not joints:
                    raise MocapFormatError(path, frame_line, "the first frame has no joint lines")
                close_frame(number)
                flat.extend(current)
                rows += 1
                frame_lines.append(frame_line)
            if frame_number != expected_number:
                if rows and last and str(expected_number).startswith(stripped):
                    truncated = (number, f"its last line, frame number {expected_number}, is cut short")
                    break
                raise MocapFormatError(path, number, f"frame number {frame_number}, expected {expected_number}")
            expected_number = frame_number + 1
            current = []
            joint_position = 0
            frame_line = number
            continue
        if current is None:
            raise MocapFormatError(path, number, f"'{stripped[:40]}' before the first frame number")
        words = stripped.split()
        joint = words[0]
        if not rows or joint_position >= len(joints) or joints[joint_position] != joint:
            joint = checked_name(path, number, joint, "joint")  # (a name the first frame gave was checked there)
        try:
            values = [float(w) for w in words[1:]]
        except ValueError:
            if rows and last and _is_number_prefix(words[-1]) and all(
                    is_number(w) for w in words[1:-1]):
                truncated = (number, f"its last line (joint '{joint}') is cut short")
                break
            raise MocapFormatError(path, number, f"joint '{joint}': a value is not a number") from None
        if not rows:  # the first frame defines the layout
            if joint in joints:
                raise MocapFormatError(path, number, f"joint '{joint}' appears twice in frame {first_number}")
            joint_lines[joint] = number
            joints.append(joint)
            widths.append(len(values))
        else:
            if joint_position >= len(joints) or joints[joint_position] != joint:
                if (last and joint_position < len(joints) and len(words) == 1
                        and joints[joint_position].startswith(joint)):
                    truncated = (number, f"its last line (joint '{joints[joint_position]}') is cut short")
                    break
                wanted = joints[joint_position] if joint_position < len(joints) else "a frame number"
                raise MocapFormatError(path, number, f"expected joint '{wanted}', got '{joint}'")
            if len(values) != widths[joint_position]:
                if last and len(values) < widths[joint_position]:
                    truncated = (number, f"its last line (joint '{joint}') has {len(values)} of "
                                         f"{widths[joint_position]} values")
                    break
                raise MocapFormatError(path, number, f"joint '{joint}' has {len(values)} values, "
                                       f"frame {first_number} gave it {widths[joint_position]}")
        current.extend(values)
        joint_position += 1
    if current is not None and truncated is None:
        if not joints:
            raise MocapFormatError(path, frame_line, "the first frame has no joint lines")
        if rows and joint_position < len(joints):
            truncated = (frame_line, f"frame {expected_number - 1} has {joint_position} of {len(joints)} joints")
        else:
            close_frame(total_lines[0])
            flat.extend(current)
            rows += 1
            frame_lines.append(frame_line)
    if not rows:
        raise MocapFormatError(path, None, "no frames")
    if truncated is not None:
        warn_input(path, truncated[0], f"cut mid-frame: {truncated[1]}; read the {rows} complete frames "
                                       f"before it")

    channel_names = _channel_names(path, joints, widths, skeleton, joint_lines)
    joint_of = [position for position, width in enumerate(widths) for _ in range(width)]

    def line_of(row: int, channel: int) -> int:  # the line of a value: its joint's line in that frame
        # (the file read again up to it: asked only of a value a warning or an error names)
        skipped = joint_of[channel] + 1
        for number, _, _ in _content_lines(path, [0]):
            if number > frame_lines[row]:
                skipped -= 1
                if not skipped:
                    return number
        return frame_lines[row]

    frames = frames_array(path, channel_names, np.frombuffer(flat, dtype=np.float64).reshape(rows, len(channel_names)),
                          int(first_number), line_of)
    radians = declared[1] if declared is not None else (skeleton is not None and not skeleton.angles_in_degrees)
    angles = [k for k, name in enumerate(channel_names) if name not in _root_translation(joints, widths, skeleton)]
    if radians:  # every angle to degrees, as Motion.frames are; the root's translation stays in length units
        frames[:, angles] = np.rad2deg(frames[:, angles])
    else:
        bones = [k for k in angles if not channel_names[k].startswith("root.")]  # (a root's turns add up)
        _say_radians_read_as_degrees(path, frames[:, bones], declared, skeleton)
    return Motion(path=path, joints=joints, joint_widths=widths, channel_names=channel_names, frames=frames,
                  frame_rate=float(frame_rate), first_frame_number=int(first_number), skeleton=skeleton,
                  file_radians=None if declared is None else declared[1], joint_lines=joint_lines)


# A take of this many frames whose every joint angle (below the root) stays within +-pi "degrees" is in radians: a
# person's joints turn by more than 3 degrees in a second of motion.
RADIAN_LOOKING_FRAMES = 120


def _say_radians_read_as_degrees(path, angles: np.ndarray, declared, skeleton: AsfSkeleton | None) -> None:
    """A warning where a file read as degrees has every joint angle of RADIAN_LOOKING_FRAMES frames or more within
    +-pi and some moving: its exporter wrote radians and said degrees (or said nothing, and its skeleton says
    degrees)."""
    if len(angles) < RADIAN_LOOKING_FRAMES or angles.size == 0:
        return
    with np.errstate(invalid="ignore"):
        largest = float(np.nanmax(np.abs(angles), initial=0.0))
        moving = float(np.nanmax(np.nanmax(angles, axis=0) - np.nanmin(angles, axis=0), initial=0.0))
    if largest > np.pi + 1e-6 or moving < 0.05:
        return
    said = (f"its header says :DEGREES (line {declared[0]})" if declared is not None else
            f"it says no unit and {os.path.basename(skeleton.path)} says 'angle deg'" if skeleton is not None else
            "it says no unit (degrees, CMU's)")
    warn_input(path, None, f"every joint angle of its {len(angles)} frames is within +-{largest:.2f} and {said}: "
                           f"its values look like radians, read as degrees; if they are radians, give the header "
                           f":RADIANS")


def _root_translation(joints, widths, skeleton: AsfSkeleton | None) -> set[str]:
    """The channels of the root's position: root.tx/ty/tz by the skeleton's names; without a skeleton, the first
    three of a root of six values (the Acclaim order TX TY TZ RX RY RZ)."""
    if skeleton is not None:
        return {"root.tx", "root.ty", "root.tz"}
    width = dict(zip(joints, widths)).get("root", 0)
    return {"root.0", "root.1", "root.2"} if width == 6 else set()


def _channel_names(path, joints, widths, skeleton: AsfSkeleton | None, lines: dict[str, int]) -> list[str]:
    names = []
    for joint, width in zip(joints, widths):
        dofs = None
        if skeleton is not None:
            if joint != "root" and joint not in skeleton.bones:
                raise MocapFormatError(path, lines.get(joint), f"joint '{joint}' is not a bone of skeleton "
                                                               f"{skeleton.path}")
            dofs = skeleton.dof_names(joint)
            if len(dofs) != width:
                raise MocapFormatError(path, lines.get(joint), f"joint '{joint}' has {width} values per frame but "
                                       f"{skeleton.path} gives it {len(dofs)} dofs ({' '.join(dofs)})")
        names.extend(f"{joint}.{dofs[k] if dofs else k}" for k in range(width))
    return names
