"""Every input primctl learns from or replays, and one way to open it, `open_source`: a file of joint angles
(AMC, BVH), C3D markers, the virtual markers of a joint-angle file on a body model (`files.Recording`, made as
`markers.MarkerOptions` says), or a recording of the bus (MCAP, LCM log: `logs.LogSource`). The formats are
parsed by primctl.mocap; the lab's live stream (`primctl start --source lcm`) is read by the engine itself."""

from __future__ import annotations

import os

from primctl.live.names import DEFAULT_PREFIX
from primctl.mocap import MocapFormatError
from primctl.mocap.captures import is_marker_capture
from primctl.sources.files import Recording
from primctl.sources.logs import LogSource, is_bus_recording, log_events
from primctl.sources.markers import MarkerOptions

__all__ = ["LogSource", "MarkerOptions", "Recording", "check_readable", "is_bus_recording", "log_events", "needs_body",
           "open_source"]


def needs_body(path, markers: MarkerOptions) -> bool:
    """Whether the file at `path` is marker input, solved on a body model: a C3D file, or a joint-angle file
    turned into virtual markers. (A recording of the bus may carry markers: it is given the body too.)"""
    return markers.virtual or is_marker_capture(path)


def check_readable(path) -> None:
    """MocapFormatError naming an input that cannot be opened at all (missing, unreadable, a folder), for the
    commands that read a list of files: said before the first one is worked on, not after."""
    try:
        with open(path, "rb"):
            pass
    except OSError as error:
        raise MocapFormatError(os.fspath(path), None, f"cannot read: {error.strerror or error}") from None


def open_source(path, markers: MarkerOptions | None = None, *, asf=None, body=None, bus: bool = True,
                prefix: str = DEFAULT_PREFIX, frame_rate: float | None = None):
    """The input at `path`, by its name: a recording of the bus as a LogSource (bus=False: refused, for the
    offline pipeline, which learns from files; `prefix`: the session's, whose input channels it is read for),
    anything else as a Recording (`asf`: the skeleton of an AMC file). Marker input is solved on `body`, by
    default markers.body(), loaded only when the input needs it (for a C3D file without a model or marker set
    named: the shipped set its labels match best). frame_rate: an AMC file's (default CMU's 120 Hz)."""
    markers = markers or MarkerOptions()
    log = is_bus_recording(path)
    if log and not bus:
        raise MocapFormatError(os.fspath(path), None, "a recording of the bus: offline learning reads AMC, BVH, "
                                                      "C3D or TRC files; replay it into the engine with "
                                                      "primctl start --source")
    c3d_chooses = markers.chooses_marker_set and is_marker_capture(path)
    if body is None and (log or needs_body(path, markers)) and not c3d_chooses:  # (else: by the file's labels)
        body = markers.body()
    if log:
        return LogSource(path, prefix=prefix, body=body)
    return Recording(path, markers, asf=asf, body=body, frame_rate=frame_rate)
