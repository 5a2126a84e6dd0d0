"""C3D marker files (read with the `c3d` package from PyPI): their points as they are, and as the markers of a
marker set.

What real files hold, and how it is read:
- Formats: the header and the parameters are read by the package; the point data by this module, in blocks of
  frames: Intel, DEC and SGI/MIPS processors, floats (POINT:SCALE negative) or 16-bit integers scaled by
  POINT:SCALE. The analog samples per frame (skipped) are the header's.
- Gaps: a sample is missing when its residual word is negative (the C3D convention, Vicon) or when it lies at
  exactly (0, 0, 0) (some Qualisys exports mark a gap so, with a residual that decodes as valid): both NaN.
- Units: POINT:UNITS holds one unit for every point, or one per point; positions become metres.
- Points that are not markers: the outputs a file lists by kind (POINT:ANGLES, FORCES, MOMENTS, POWERS,
  SCALARS, REACTIONS, MODELED_MARKERS), points whose unit is not a length (angles in degrees), Plug-in Gait's
  segment frames (PELO, LFEA, ...: a segment code and O, A, L or P), unlabelled points (`*12`, `uname*3`).
- Labels: the part after the last ':' (`male:LFHD`, `Subject:LFHD`), then a prefix most marker labels share
  when it ends in a separator (`Subject_LFHD`, `S01-LFHD`, `Bob LFHD`, beside a reference marker `Ref`);
  matched to the set's names ignoring case. A label map {C3D label: marker name} renames first; an entry naming
  a label the file lacks, or a marker the set lacks, is refused (a typo would otherwise lose that marker without
  a word). String parameters padded with NUL bytes read as padded with spaces.
- The lab's up axis, where the file says it: POINT:Y_SCREEN (the axis drawn upwards, '+Z' for most labs).
"""

from __future__ import annotations

import dataclasses
import os
import re
import warnings

import numpy as np

from primctl.mocap.errors import MocapFormatError, check_frame_rate, warn_input

UNIT_SCALE = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "dm": 0.1}
# Units of points that are computed quantities, not positions (Plug-in Gait's angles, forces, moments, powers).
NON_LENGTH_UNITS = {"deg", "rad", "n", "nm", "nmm", "w", "mw", "w/kg", "n/kg", "nmm/kg", "nm/kg", "%"}
# The POINT parameters that list points of a kind that is not a marker (Vicon Nexus, Plug-in Gait).
NON_MARKER_KINDS = ("ANGLES", "FORCES", "MOMENTS", "POWERS", "SCALARS", "REACTIONS", "MODELED_MARKERS")
# Plug-in Gait's segment frames: each segment's origin (O) and a point along its anterior (A), lateral (L) and
# proximal (P) axes, stored as points beside the markers.
PLUG_IN_GAIT_SEGMENTS = ("PEL", "HED", "TRX", "LFE", "RFE", "LTI", "RTI", "LFO", "RFO", "LTO", "RTO", "LCL",
                         "RCL", "LHU", "RHU", "LRA", "RRA", "LHN", "RHN")
_SEGMENT_FRAME = re.compile(f"^({'|'.join(PLUG_IN_GAIT_SEGMENTS)})[OALP]$")
_UNLABELLED = re.compile(r"^(\*\d*|uname\*\d+|unlabell?ed.*)$", re.IGNORECASE)
PREFIX_SEPARATORS = "_-. "
AXES = ("+x", "-x", "+y", "-y", "+z", "-z")


def axis_name(text: str) -> str | None:
    """An axis as C3D's screen parameters write it ('+Z', '-x', or 'z' for '+z') in AXES' form, or None."""
    axis = str(text).strip().lower().replace(" ", "")
    axis = axis if axis[:1] in "+-" else "+" + axis
    return axis if axis in AXES else None


# Farther from the lab's origin than any capture volume reaches (metres): such a sample is damaged, a gap.
MAX_COORDINATE_M = 100.0
BEYOND = f"beyond {MAX_COORDINATE_M:g} m"  # the kind of gap such samples are counted as


@dataclasses.dataclass
class C3dPoints:
    """The marker points of a C3D file, as the lab recorded them (a TRC file is read into the same: trc_file.py)."""

    path: str
    labels: list[str]          # the marker points' labels as the file writes them (padding removed), file order
    names: list[str]           # their names (prefix stripped)
    positions: np.ndarray      # (n, len(names), 3) metres in the lab's frame, NaN in gaps
    frame_rate: float
    prefix: str                # what was stripped before each name ("" none, "male:" ...)
    extra: list[str]           # labels of the points that are not markers (outputs, unlabelled)
    up_axis: str | None        # what the file says points up ('+z'), None when it does not say
    gaps: dict[str, np.ndarray]  # per marker point, its gap samples by how the file marks them:
                                 # "negative residual", "zero position", "beyond 100 m" (a damaged sample)
    units: list[str] = dataclasses.field(default_factory=list)  # per marker point, its POINT:UNITS
    first_frame: int = 1       # the file's number of its first frame (Vicon Nexus's frame numbers: 695, ...)

    @property
    def name(self) -> str:
        return os.path.basename(self.path).split(".")[0]

    def __len__(self) -> int:
        return self.positions.shape[0]


@dataclasses.dataclass
class MarkerRecording:
    path: str
    names: list[str]          # the marker set's names, in its order
    positions: np.ndarray     # (n, M, 3) metres in the lab's frame, NaN where occluded
    frame_rate: float
    unmatched_labels: list[str]   # names of the file's marker points that are no marker of the set
    found: list[str]          # the set's markers the file has (in the set's order)
    missing: list[str]        # the set's markers it lacks
    up_axis: str | None       # as C3dPoints.up_axis
    gaps: dict[str, int]      # as C3dPoints.gaps, over the set's markers
    prefix: str = ""          # what was stripped before the found markers' labels (C3dPoints.prefix, or its part
                              # up to the ':' where the set's names are the labels with the shared prefix kept)

    @property
    def name(self) -> str:
        return os.path.basename(self.path).split(".")[0]

    def __len__(self) -> int:
        return self.positions.shape[0]

    def gap_fraction(self) -> float:
        """The share of the found markers' samples that are gaps."""
        found = np.isin(self.names, self.found)
        if not found.any() or len(self) == 0:
            return 0.0
        return float(np.isnan(self.positions[:, found, 0]).mean())


def _strings(parameter) -> list[str]:
    """A string parameter's entries, padding removed ([] when it holds none): spaces (C3D's padding), and a NUL
    byte with whatever follows it (how some writers pad)."""
    try:
        values = parameter.string_array
    except (AttributeError, ValueError, TypeError, IndexError):
        return []
    return [str(v).split("\0", 1)[0].strip() for v in np.ravel(values)]


def _point_labels(reader, count: int) -> list[str] | None:
    """POINT:LABELS followed by LABELS2, LABELS3, ... (files of more than 255 points), one per point; None when
    the file has no POINT:LABELS. Points beyond the labels get the unlabelled name `*k`."""
    first = reader.get("POINT:LABELS")
    if first is None:
        return None
    labels = _strings(first)
    more = 2
    while len(labels) < count and reader.get(f"POINT:LABELS{more}") is not None:
        labels += _strings(reader.get(f"POINT:LABELS{more}"))
        more += 1
    labels = labels[:count]
    return labels + [f"*{k}" for k in range(len(labels), count)]


def _point_units(path, reader, labels: list[str]) -> list[str]:
    """The unit of every point: POINT:UNITS holds one for all of them or one per point (default mm)."""
    parameter = reader.get("POINT:UNITS")
    units = [u.lower() for u in _strings(parameter)] if parameter is not None else []
    units = [u for u in units if u] or ["mm"]
    if len(units) == 1:
        return units * len(labels)
    if len(units) == len(labels):
        return units
    if len(set(units)) == 1:
        return [units[0]] * len(labels)
    raise MocapFormatError(path, None, f"POINT:UNITS holds {len(units)} different units ({', '.join(units[:6])}...) "
                                       f"for {len(labels)} points: give one, or one per point")


def _stated_up_axis(reader) -> str | None:
    """POINT:Y_SCREEN as '+z', '-y', ...: the lab axis its software draws upwards."""
    parameter = reader.get("POINT:Y_SCREEN")
    values = _strings(parameter) if parameter is not None else []
    return axis_name(values[0]) if values else None


def _non_markers(reader, labels: list[str], units: list[str]) -> set[int]:
    """The points that are not markers (see the module's notes)."""
    listed = set()
    for kind in NON_MARKER_KINDS:
        parameter = reader.get(f"POINT:{kind}")
        if parameter is not None:
            listed |= set(_strings(parameter)) - {""}
    return {k for k, (label, unit) in enumerate(zip(labels, units))
            if not label or label in listed or unit in NON_LENGTH_UNITS or _UNLABELLED.match(label)
            or _SEGMENT_FRAME.match(label)}


def common_prefix(labels: list[str]) -> str:
    """The prefix up to and including a separator (PREFIX_SEPARATORS) that most labels share, more than half of
    them and at least two, leaving each of them a name (the longest of those most share): 'Subject_' of
    Subject_LFHD, Subject_RFHD, and of Subject_LFHD, Subject_RFHD, Subject_C7 beside a reference marker Ref; ''
    when none has most of them (LKNE, LANK share 'L', which is part of the names; L_ASIS, R_ASIS, C7)."""
    shared: dict[str, int] = {}
    for label in set(labels):
        for end, character in enumerate(label[:-1]):
            if character in PREFIX_SEPARATORS:
                shared[label[:end + 1]] = shared.get(label[:end + 1], 0) + labels.count(label)
    best = max(shared.items(), key=lambda item: (item[1], len(item[0])), default=("", 0))
    return best[0] if best[1] >= 2 and 2 * best[1] > len(labels) else ""


def marker_names(labels: list[str]) -> tuple[list[str], str]:
    """The names of marker labels, and the prefix stripped: the part after the last ':' (`male:LFHD`), then
    the prefix most of them share (common_prefix), from those that have it."""
    before = {label.rpartition(":")[0] for label in labels}
    after_colon = [label.rpartition(":")[2].strip() for label in labels]
    shared = common_prefix(after_colon)
    colon = before.pop() + ":" if len(before) == 1 and "" not in before else ""
    names = [name[len(shared):] if shared and name.startswith(shared) else name for name in after_colon]
    return names, colon + shared


_READER = None


def _reader_class():
    """The package's reader, without its check that the analog rate over the point rate is an exact integer in
    float32 (a 59.94 Hz take with analog at 539.46 Hz, 9 samples a frame, fails it; a DEC file without analog fails
    it too, the package decoding its ANALOG:RATE of 0.0 as -1.7e38): the samples per frame are the header's,
    checked against the analog count. The other checks are the package's."""
    global _READER
    if _READER is None:
        import c3d  # heavy (about 0.4 s): imported by C3D input only

        class Reader(c3d.Reader):
            def _check_metadata(self):
                header = self._header
                for what, stated, parameter in (("point count", header.point_count, self.point_used),
                                                ("scale factor", header.scale_factor, self.point_scale),
                                                ("frame rate", header.frame_rate, self.point_rate)):
                    if stated != parameter:
                        raise ValueError(f"the header's {what} {stated} is not POINT:{_PARAMETER_OF[what]} "
                                         f"{parameter}")
                if header.analog_count != self.analog_used * header.analog_per_frame:
                    raise ValueError(f"the header's analog count {header.analog_count} is not ANALOG:USED "
                                     f"{self.analog_used} x its {header.analog_per_frame} samples per frame")

        _READER = Reader
    return _READER


_PARAMETER_OF = {"point count": "USED", "scale factor": "SCALE", "frame rate": "RATE"}
_BYTES_PER_READ = 1 << 24  # the data section is read in blocks of whole frames of about this size (16 MiB)
PROCESSOR_INTEL, PROCESSOR_DEC, PROCESSOR_MIPS = 84, 85, 86


def _dec_floats(words: np.ndarray) -> np.ndarray:
    """DEC F-floating numbers (as little-endian uint32 of their bytes) as float32: the two 16-bit words swapped,
    the exponent 2 less (DEC's fraction 0.1f against IEEE's 1.f, its bias 128); an exponent of 0 is 0.0 (and 1 or
    2, numbers below 1e-38, become 0.0 too)."""
    swapped = ((words >> 16) | (words << 16)).astype(np.uint32)
    exponent = (swapped >> 23) & 0xFF
    return np.where(exponent > 2, swapped - np.uint32(2 << 23), np.uint32(0)).astype(np.uint32).view(np.float32)


def _point_samples(reader, handle, count: int, kept: list[int], expected: int) -> tuple[np.ndarray, np.ndarray]:
    """The kept points' samples from the data section: (n, kept, 3) coordinates (float32, the file's unit; the
    integer format scaled by POINT:SCALE) and (n, kept) whether each is a gap by its residual word (negative; a
    coordinate that is not a number with a valid residual is a damaged sample, read_c3d_points' to count). Read in
    blocks of frames, whatever the processor (Intel, DEC, SGI/MIPS); n is at most `expected`, fewer when the file
    is cut short."""
    header = reader.header
    handle.seek(512 * (int(header.parameter_block) - 1) + 3)
    processor = handle.read(1)[0]
    scale = float(reader.point_scale)
    real = scale < 0
    word = 4 if real else 2
    point_bytes = 4 * count * word
    frame_bytes = point_bytes + int(header.analog_count) * word
    start = 512 * (int(header.data_block) - 1)
    if start < 1024:  # the header's block and at least one of parameters come first
        raise ValueError(f"the header's first data block is {header.data_block}")
    handle.seek(0, os.SEEK_END)
    frames = max(0, min(expected, (handle.tell() - start) // frame_bytes))
    order = ">" if processor == PROCESSOR_MIPS else "<"
    kind = (order + "f4") if real else (order + "i2")
    xyz = np.empty((frames, len(kept), 3), np.float32)
    gap = np.empty((frames, len(kept)), bool)
    handle.seek(start)
    per_read = max(1, _BYTES_PER_READ // frame_bytes)  # analog data (EMG at 10 kHz) can make frames large
    for first in range(0, frames, per_read):
        n = min(per_read, frames - first)
        block = np.frombuffer(handle.read(n * frame_bytes), np.uint8).reshape(n, frame_bytes)[:, :point_bytes]
        block = np.ascontiguousarray(block)
        if real and processor == PROCESSOR_DEC:
            values = _dec_floats(block.view("<u4")).reshape(n, count, 4)[:, kept]
        else:
            values = block.view(kind).reshape(n, count, 4)[:, kept]
        samples = values[:, :, :3].astype(np.float32) * np.float32(1.0 if real else abs(scale))
        residual = values[:, :, 3].astype(np.float32)
        xyz[first:first + n] = samples
        with np.errstate(invalid="ignore"):
            gap[first:first + n] = ~(residual > -1.0 if real else residual >= 0)
    return xyz, gap


def _first_frame(reader) -> int:
    """The file's number of its first frame: TRIAL:ACTUAL_START_FIELD (a frame number in two 16-bit words, low
    first; the package counts the high word as 65535, one frame too few past 65535), else the header's."""
    start = reader.get("TRIAL:ACTUAL_START_FIELD")
    if start is not None:
        words = np.ravel(start.uint16_array)
        if len(words) == 2:
            return int(words[0]) + 65536 * int(words[1])
    return int(reader.first_frame)


def _frames_announced(reader) -> int:
    """How many frames the file announces: from its first frame (_first_frame) to its last, as the package finds
    it."""
    return max(0, int(reader.last_frame) - _first_frame(reader) + 1)


C3D_MARKER = 0x50  # the second byte of every C3D file


def _cut_before_data(handle) -> str | None:
    """What a C3D file that ends before its point data begin holds (a copy or download that stopped: the package's
    errors on it, "unpack requires a buffer of 512 bytes", say nothing of it), or None. A file whose second byte is
    not C3D's is left to the package to refuse."""
    handle.seek(0, os.SEEK_END)
    size = handle.tell()
    handle.seek(0)
    head = handle.read(512)
    if size < 2 or head[1] != C3D_MARKER:
        return "empty (0 bytes)" if size == 0 else None
    if size < 512:
        return f"{size} bytes, less than the 512 of a C3D header"
    parameters = 512 * (head[0] - 1)
    handle.seek(parameters + 3)
    processor = handle.read(1)
    order = "big" if processor == bytes([PROCESSOR_MIPS]) else "little"
    data = 512 * (int.from_bytes(head[16:18], order) - 1)
    if size <= parameters + 3 or size < data:
        return f"{size} bytes, where its header puts the point data at byte {data}"
    return None


def read_c3d_points(path) -> C3dPoints:
    """The marker points of a C3D file (every frame), or MocapFormatError naming the file and what is wrong."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as handle, warnings.catch_warnings(record=True) as noted:
            cut = _cut_before_data(handle)
            if cut is not None:
                raise MocapFormatError(path, None, f"cut short before its point data: {cut} (a copy or download "
                                                   f"that did not finish?)")
            handle.seek(0)
            warnings.simplefilter("always")  # the package's own warnings: said once, below, in our words
            reader = _reader_class()(handle)
            count = int(reader.point_used)
            if count <= 0:
                raise MocapFormatError(path, None, "holds no points (POINT:USED is 0): a C3D file of markers "
                                                   "is needed")
            labels = _point_labels(reader, count)
            if labels is None:
                raise MocapFormatError(path, None, f"has no POINT:LABELS parameter: its {count} points have no "
                                                   f"names, so none can be told to be a marker")
            units = _point_units(path, reader, labels)
            skipped = _non_markers(reader, labels, units)
            kept = [k for k in range(count) if k not in skipped]
            names, prefix = marker_names([labels[k] for k in kept])
            outputs = {k for k, name in zip(kept, names) if _SEGMENT_FRAME.match(name) or _UNLABELLED.match(name)}
            if outputs:  # prefixed like the markers (Subject_PELO)
                skipped |= outputs
                names = [name for k, name in zip(kept, names) if k not in outputs]
                kept = [k for k in kept if k not in outputs]
            for k in kept:
                if units[k] not in UNIT_SCALE:
                    raise MocapFormatError(path, None, f"POINT:UNITS is '{units[k]}' for point {labels[k]}, "
                                                       f"expected one of {sorted(UNIT_SCALE)}")
            rate = reader.point_rate
            up_axis = _stated_up_axis(reader)
            expected, first_frame = _frames_announced(reader), _first_frame(reader)
            samples, negative = _point_samples(reader, handle, count, kept, expected)
    except MocapFormatError:
        raise
    except OSError as error:
        raise MocapFormatError(path, None, f"cannot read ({error.strerror or error})") from error
    except MemoryError:
        raise MocapFormatError(path, None,
                               "not a readable C3D file (its header claims sizes too large to read)") from None
    except Exception as error:  # noqa: BLE001 - any failure of the third-party parser on these bytes
        # (ValueError, KeyError, struct.error, EOFError, but also AttributeError, UnboundLocalError,
        # OverflowError on damaged parameter sections) means the same thing: the file cannot be read.
        raise MocapFormatError(path, None, f"not a readable C3D file ({type(error).__name__}: {error})") from None
    rate = check_frame_rate(path, None, rate, "POINT:RATE")
    if len(samples) == 0:
        raise MocapFormatError(path, None, "no point frames")
    if not kept:
        raise MocapFormatError(path, None, f"none of its {count} points is a marker (all are computed outputs or "
                                           f"unlabelled: {', '.join(labels[:6])}...)")
    if len(samples) < expected:
        warn_input(path, None, f"cut short: the header announces {expected} frames, the file holds "
                               f"{len(samples)}; read those {len(samples)}")
    scale = np.array([UNIT_SCALE[units[k]] for k in kept])
    zero = ~negative & np.all(samples == 0.0, axis=2)
    positions = samples.astype(np.float64)
    del samples
    positions *= scale[None, :, None]
    # A sample no capture volume holds (beyond MAX_COORDINATE_M, or not a number): a damaged sample, a gap.
    with np.errstate(invalid="ignore"):
        wild = ~negative & ~zero & ~np.all(np.abs(positions) <= MAX_COORDINATE_M, axis=2)
    positions[negative | zero | wild] = np.nan
    return C3dPoints(path=path, labels=[labels[k] for k in kept], names=names, positions=positions,
                     frame_rate=rate, prefix=prefix, extra=[labels[k] for k in sorted(skipped)], up_axis=up_axis,
                     gaps={"negative residual": negative.sum(axis=0), "zero position": zero.sum(axis=0),
                           BEYOND: wild.sum(axis=0)},
                     units=[units[k] for k in kept], first_frame=first_frame)


def read_subject_measurements(path) -> dict[str, float]:
    """The subject's measurements a C3D file stores, as Vicon Nexus writes Plug-in Gait's (the PROCESSING group:
    LLEGLENGTH, INTERASISDISTANCE, RKNEEWIDTH, ... in mm): {NAME upper case: value} of its single numbers; {}
    when the file has none."""
    out = {}
    with open(os.fspath(path), "rb") as handle, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            group = _reader_class()(handle).get("PROCESSING")
            items = list(group.param_items()) if group is not None else []
        except Exception:  # noqa: BLE001 - read_c3d_points names what is wrong with an unreadable file
            return {}
        for name, parameter in items:
            if not isinstance(name, str) or parameter.bytes_per_element != 4:
                continue
            values = np.asarray(parameter.float_array, dtype=float).ravel()
            if values.size == 1 and np.isfinite(values[0]):
                out[name.strip().upper()] = float(values[0])
    return out


def _listed(names, limit: int = 12) -> str:
    names = list(names)
    return ", ".join(names[:limit]) + (f" and {len(names) - limit} more" if len(names) > limit else "")


def check_label_map(points: C3dPoints, marker_names_: list[str], label_map: dict[str, str], source: str) -> None:
    """MocapFormatError (naming the label map `source`) for an entry whose label the file does not have
    (listing the labels it has) or whose marker the set does not have (listing the set's)."""
    known = {label.casefold() for label in points.labels} | {name.casefold() for name in points.names}
    extra = {label.casefold() for label in points.extra}
    markers = {name.casefold() for name in marker_names_}
    for label, marker in label_map.items():
        if label.strip().casefold() in extra:
            raise MocapFormatError(source, None, f"[labels] \"{label}\" is a point of {points.path} that is not a "
                                                 f"marker (a computed output or unlabelled)")
        if label.strip().casefold() not in known:
            raise MocapFormatError(source, None, f"[labels] \"{label}\" is not a label of {points.path} (it has "
                                                 f"{_listed(points.names, 60)})")
        if marker.strip().casefold() not in markers:
            raise MocapFormatError(source, None, f"[labels] \"{label}\" = \"{marker}\": the marker set has no "
                                                 f"marker {marker} (it has {_listed(marker_names_, 60)})")
    # Entries giving one marker points of the file that are not the same ones: which the marker is, the map does
    # not say (a point's whole label and its name are one choice).
    given: dict[str, tuple[str, set[int]]] = {}
    for label, marker in label_map.items():
        key = label.strip().casefold()
        matched = {k for k, (whole, name) in enumerate(zip(points.labels, points.names))
                   if key in (whole.strip().casefold(), name.casefold())}
        other = given.setdefault(marker.strip().casefold(), (label, matched))
        if other[0] != label and not (other[1] & matched):
            raise MocapFormatError(source, None, f"[labels] \"{other[0]}\" and \"{label}\" both give marker "
                                                 f"{marker.strip()} a point of {points.path}: a marker is one point")


def mapped_names(points: C3dPoints, label_map: dict[str, str] | None = None) -> list[str]:
    """The marker points' names after the label map (its keys: a label as written, or its name)."""
    renamed = {label.strip().casefold(): marker.strip() for label, marker in (label_map or {}).items()}
    return [renamed.get(label.casefold(), renamed.get(name.casefold(), name))
            for label, name in zip(points.labels, points.names)]


def match_markers(points: C3dPoints, marker_names_: list[str], label_map: dict[str, str] | None = None
                  ) -> MarkerRecording:
    """The file's marker points as the set's markers, in the set's order (NaN for the markers it lacks)."""
    by_name = {name.casefold(): m for m, name in enumerate(marker_names_)}
    keys = {label.strip().casefold() for label in (label_map or {})}
    candidates: dict[int, list[tuple[int, int, int]]] = {}  # marker -> (rank, frames with data, point)
    unmatched = []
    prefix = points.prefix
    for k, (label, target) in enumerate(zip(points.labels, mapped_names(points, label_map))):
        m = by_name.get(target.casefold())
        whole = label.rpartition(":")[2].strip()  # the label with the prefix most labels share kept
        if m is None and target == points.names[k] and whole != target and whole.casefold() in by_name:
            # A set whose names have that prefix's form (L_ASI, L_KNE, ... beside R_ASI, R_KNE of a file missing a
            # right marker: "L_" is most of the labels' prefix): the name is the label.
            m = by_name[whole.casefold()]
            prefix = points.prefix[:len(points.prefix) - len(whole) + len(target)]
        if m is None:
            unmatched.append(points.names[k])
            continue
        # A label map entry for the point's whole label outranks one for its name, which outranks the name alone.
        rank = 2 if label.strip().casefold() in keys else 1 if points.names[k].casefold() in keys else 0
        candidates.setdefault(m, []).append((rank, int(np.isfinite(points.positions[:, k, 0]).sum()), k))
    # Points of one marker under two subjects' prefixes (Bob:LFHD, Ann:LFHD): one subject's markers for the whole
    # body, the one with the most of the set's (then the most data, then the first in the file), unless the label
    # map names another's; by the data of each marker alone, a gap in Bob's RFHD took Ann's, 2 m away.
    def subject_of(k: int) -> str:
        return points.labels[k].rpartition(":")[0].strip()

    tally: dict[str, list[int]] = {}  # subject -> [markers, frames with data]
    for found_points in candidates.values():
        for _, frames, k in found_points:
            counts = tally.setdefault(subject_of(k), [0, 0])
            counts[0], counts[1] = counts[0] + 1, counts[1] + frames
    shared = any(len({subject_of(k) for _, _, k in found_points}) > 1 for found_points in candidates.values())
    preferred = max(tally, key=lambda subject: tally[subject]) if shared else None
    others: list[str] = []  # the points of other subjects left out
    column = {}
    for m, found_points in candidates.items():
        best = max(found_points, key=lambda c: (c[0], subject_of(c[2]) == preferred, c[1], -c[2]))
        column[m] = best[2]
        for rank, frames, k in found_points:
            if k == best[2]:
                continue
            if rank == best[0] and subject_of(k) != subject_of(best[2]):
                others.append(points.labels[k])
                continue
            if rank < best[0]:
                why = (f"the label map gives marker {marker_names_[m]} the point {points.labels[best[2]]}, so the "
                       f"file's point {points.labels[k]} is left out")
            else:
                same = points.labels[best[2]].strip().casefold() == points.labels[k].strip().casefold()
                order = "first" if best[2] < k else "later"
                why = (f"points {points.labels[best[2]]} and {points.labels[k]} are both marker {marker_names_[m]}: "
                       f"the one with data in {best[1]} of {len(points)} frames is used, the other ({frames}) left "
                       f"out; " + (f"a label map cannot tell points of one label apart (the {order} of the two in "
                                   f"the file is used): relabel one in the file" if same else
                                   "a label map naming whole labels chooses"))
            warn_input(points.path, None, why)
    if others:
        subjects = ", ".join(f"{subject or 'no prefix'} ({counts[0]} of the set's markers)"
                             for subject, counts in tally.items())
        other = next(subject for subject in tally if subject != preferred)
        warn_input(points.path, None, f"the labels of {len(tally)} subjects, {subjects}: {preferred or 'no prefix'}'s "
                                      f"markers are used, the {len(others)} points of the others left out; a label "
                                      f"map naming another's whole labels (\"{other}:{points.names[0]}\" = "
                                      f"\"{points.names[0]}\", ...) takes theirs")
    if not column:
        raise MocapFormatError(points.path, None, f"none of its {len(points.names)} labels "
                                                  f"({', '.join(points.names[:6])}...) is a marker of the set "
                                                  f"({', '.join(marker_names_[:6])}...); give a label map")
    positions = np.full((len(points), len(marker_names_), 3), np.nan)
    for m, k in column.items():
        positions[:, m] = points.positions[:, k]
    found = [name for m, name in enumerate(marker_names_) if m in column]
    missing = [name for m, name in enumerate(marker_names_) if m not in column]
    seen = np.isfinite(positions).all(axis=2).any(axis=0)
    unseen = [name for m, name in enumerate(marker_names_) if not seen[m]]  # missing, or never seen
    if unseen:
        warn_input(points.path, None, f"{len(unseen)} marker{'s' if len(unseen) > 1 else ''} of the set without a "
                                      f"position in any of the {len(points)} frames: {_listed(unseen, 8)}")
    columns = list(column.values())
    gaps = {kind: int(counts[columns].sum()) for kind, counts in points.gaps.items()}
    return MarkerRecording(path=points.path, names=list(marker_names_), positions=positions,
                           frame_rate=points.frame_rate, unmatched_labels=unmatched, found=found, missing=missing,
                           up_axis=points.up_axis, gaps=gaps, prefix=prefix)


def read_c3d(path, marker_names_: list[str], label_map: dict[str, str] | None = None) -> MarkerRecording:
    """A C3D file's markers as those of a marker set (read_c3d_points, then match_markers)."""
    return match_markers(read_c3d_points(path), marker_names_, label_map)


def write_c3d(path, names: list[str], positions_m: np.ndarray, frame_rate: float,
              up_axis: str | None = "+y", units: str = "mm") -> None:
    """Writes markers (n, M, 3 metres, NaN = occluded) as a C3D file in millimetres (for tests and exports),
    saying which axis points up (POINT:Y_SCREEN; primctl's model frame is Y up), or not saying (None). units: what
    POINT:UNITS says, the numbers millimetres whatever it says (another: a lab export's wrong unit, as tests write
    one)."""
    import c3d  # heavy (about 0.4 s): imported by C3D output only

    writer = c3d.Writer(point_rate=float(frame_rate), point_units=units.ljust(4))
    writer.set_point_labels(names)
    if up_axis is not None:
        writer.set_screen_axis(X="+X" if up_axis[1] != "x" else "+Y", Y=up_axis.upper())
    frames = []
    for frame in positions_m:
        points = np.zeros((len(names), 5), dtype=np.float32)
        seen = np.isfinite(frame).all(axis=1)
        points[seen, :3] = frame[seen] * 1000.0
        points[~seen, 3] = -1.0
        frames.append((points, np.zeros((0, 0), dtype=np.float32)))
    writer.add_frames(frames)
    with open(path, "wb") as handle:
        writer.write(handle)


def trim_c3d(source, target, frames: int) -> None:
    """Writes the first `frames` frames of a C3D file with all its parameters, analog data included (how the
    bundled real captures were made from the full takes)."""
    import c3d  # heavy (about 0.4 s): imported by C3D output only

    with open(source, "rb") as handle, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        writer = c3d.Writer.from_reader(c3d.Reader(handle), "copy")
    del writer._frames[frames:]  # the package's own frame list: it has no public way to drop frames
    with open(target, "wb") as handle:
        writer.write(handle)
