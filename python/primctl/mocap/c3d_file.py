"""C3D marker files (read with the `c3d` package from PyPI) as marker streams for a marker set.

Labels are matched to the marker set's names exactly, or after dropping a `Subject:` prefix and surrounding
spaces, or through an explicit label map {c3d label: marker name}. Markers of the set that the file lacks are
occluded throughout; points with a negative residual (the C3D convention for "not seen") are occluded in that
frame. Positions become metres from the file's POINT:UNITS.
"""

from __future__ import annotations

import dataclasses
import os
import warnings

import numpy as np

from primctl.mocap.errors import MocapFormatError, check_frame_rate, warn_input

UNIT_SCALE = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "dm": 0.1}


@dataclasses.dataclass
class MarkerRecording:
    path: str
    names: list[str]          # the marker set's names, in its order
    positions: np.ndarray     # (n, M, 3) metres, NaN where occluded
    frame_rate: float
    unmatched_labels: list[str]

    @property
    def name(self) -> str:
        return os.path.basename(self.path).split(".")[0]

    def __len__(self) -> int:
        return self.positions.shape[0]


def _clean(label: str) -> str:
    label = label.strip()
    return label.split(":", 1)[1].strip() if ":" in label else label


def read_c3d(path, marker_names: list[str], label_map: dict[str, str] | None = None) -> MarkerRecording:
    import c3d  # heavy (about 0.4 s): imported by C3D input only

    path = os.fspath(path)
    expected = None
    try:
        with open(path, "rb") as handle, warnings.catch_warnings(record=True) as noted:
            warnings.simplefilter("always")  # the package's own warnings: said once, below, in our words
            reader = c3d.Reader(handle)
            labels = [str(label) for label in reader.point_labels]
            units = reader.get("POINT:UNITS").string_value.strip().lower() if reader.get("POINT:UNITS") else "mm"
            rate = reader.point_rate
            expected = int(reader.last_frame) - int(reader.first_frame) + 1
            frames = [points[:, :4].copy() for _, points, _ in reader.read_frames()]
    except OSError as error:
        raise MocapFormatError(path, None, f"cannot read ({error.strerror or error})") from error
    except MemoryError:
        raise MocapFormatError(path, None, "not a readable C3D file (its header claims sizes too large to read)") from None
    except Exception as error:  # noqa: BLE001 - any failure of the third-party parser on these bytes
        # (ValueError, KeyError, struct.error, EOFError, but also AttributeError, UnboundLocalError,
        # OverflowError on damaged parameter sections) means the same thing: the file cannot be read.
        raise MocapFormatError(path, None, f"not a readable C3D file ({type(error).__name__}: {error})") from None
    del noted
    rate = check_frame_rate(path, None, rate, "POINT:RATE")
    if units not in UNIT_SCALE:
        raise MocapFormatError(path, None, f"POINT:UNITS is '{units}', expected one of {sorted(UNIT_SCALE)}")
    if not frames:
        raise MocapFormatError(path, None, "no point frames")
    label_map = dict(label_map or {})
    column = {}
    unmatched = []
    for k, label in enumerate(labels):
        name = label_map.get(label.strip(), label_map.get(_clean(label), _clean(label)))
        if name in marker_names and name not in column:
            column[name] = k
        else:
            unmatched.append(label.strip())
    if not column:
        raise MocapFormatError(path, None, f"none of its {len(labels)} labels ({', '.join(labels[:6])}...) is a marker "
                               f"of the set ({', '.join(marker_names[:6])}...); give a label map")
    data = np.stack(frames)  # (n, points, 4)
    positions = np.full((len(data), len(marker_names), 3), np.nan)
    for m, name in enumerate(marker_names):
        k = column.get(name)
        if k is None:
            continue
        xyz = data[:, k, :3] * UNIT_SCALE[units]
        unseen = data[:, k, 3] < 0
        xyz[unseen] = np.nan
        positions[:, m] = xyz
    if expected is not None and len(frames) < expected:
        warn_input(path, None, f"cut short: the header announces {expected} frames, the file holds {len(frames)}; "
                               f"read those {len(frames)}")
    seen = np.isfinite(positions).all(axis=2).any(axis=0)
    unseen = [name for name, ok in zip(marker_names, seen) if not ok]
    if unseen:
        listed = ", ".join(unseen[:8]) + (f" and {len(unseen) - 8} more" if len(unseen) > 8 else "")
        warn_input(path, None, f"{len(unseen)} marker{'s' if len(unseen) > 1 else ''} of the set without a position "
                               f"in any of the {len(frames)} frames: {listed}")
    return MarkerRecording(path=path, names=list(marker_names), positions=positions, frame_rate=rate,
                           unmatched_labels=unmatched)


def write_c3d(path, names: list[str], positions_m: np.ndarray, frame_rate: float) -> None:
    """Writes markers (n, M, 3 metres, NaN = occluded) as a C3D file in millimetres (for tests and exports)."""
    import c3d  # heavy (about 0.4 s): imported by C3D output only

    writer = c3d.Writer(point_rate=float(frame_rate), point_units="mm  ")
    writer.set_point_labels(names)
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
