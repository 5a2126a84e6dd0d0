"""How marker input is made and solved: the body model the markers belong to and its marker set (named, or
the preset a C3D file's labels match best), how a C3D file's labels are named, which lab axis points up, and
the imperfections of virtual markers."""

from __future__ import annotations

import collections
import dataclasses
import heapq
import os


from primctl.config import ConfigError
from primctl.kinematics.body import MARKER_SET_FILES, default_body, load_body, marker_set_shown
from primctl.kinematics.lab_frame import UP_AXIS_CHOICES
from primctl.kinematics.markerset import DEFAULT_MARKER_SET, MARKER_SETS, MarkerSetError, choose_marker_set
from primctl.kinematics.subject import load_subject
from primctl.tomlfile import read_toml


def stream_marker_lines(frame_names, streamed: list[str], marker_set: str) -> list[str]:
    """What a live stream's first marker frame shows of the set's markers (`streamed`: their names on the stream,
    MarkerOptions.stream_names): how many of them it names and which it does not; with a shipped set whose
    markers it names fewer of than another shipped set's (whether or not it names them all), that set
    suggested."""
    have = set(frame_names)
    missing = [name for name in streamed if name not in have]
    where = marker_set_shown(marker_set) if marker_set else "the body's"
    lines = [f"markers on the bus: {len(streamed) - len(missing)} of the {where} set's {len(streamed)} in the first "
             f"frame" + (f"; missing: {' '.join(missing)}" if missing else "")]
    # (also when it names them all: another set may be more of its names)
    best = choose_marker_set(frame_names)
    found = sum(1 for name in MARKER_SETS[best] if name.casefold() in {n.casefold() for n in have})
    if best != marker_set and found > len(streamed) - len(missing):
        if marker_set in MARKER_SET_FILES:
            lines.append(f"warning: the stream's names are those of the {best} set ({found} of its "
                         f"{len(MARKER_SETS[best])}): start again with --marker-set {best}")
        else:  # a calibrated subject's set, or one's own file: made for another set
            lines.append(f"warning: the stream's names are those of the {best} set ({found} of its "
                         f"{len(MARKER_SETS[best])}), the {where} set names {len(streamed) - len(missing)} "
                         f"of them: was it made for another set? calibrate the subject on a trial of this stream's "
                         f"set (primctl calibrate, or --marker-set {best})")
    counts = collections.Counter(name for name in frame_names if name in set(streamed))
    twice = [name for name in streamed if counts[name] > 1]
    if twice:
        lines.append(f"warning: the frames name {len(twice)} of the set's markers more than once: {_listed(twice)} "
                     f"(two subjects, their prefixes stripped?): the engine reads the last of each; --label-map "
                     f"names one subject's markers")
    if len(missing) == len(streamed):
        unknown = sorted(have)[:6]
        lines.append(f"warning: none of the set's markers is on the bus (the frames name {' '.join(unknown)}"
                     f"{' ...' if len(have) > 6 else ''}): primd matches names exactly; --label-map renames them")
    return lines


class StreamMarkerCheck:
    """stream_marker_lines of a live stream's first frame that sees a marker (a bridge may send frames before its
    subject is tracked: no names, or every marker hidden): `frame(names, valid)` returns its lines once, then
    nothing (`done`)."""

    def __init__(self, streamed: list[str], marker_set: str):
        self.streamed, self.marker_set = list(streamed), marker_set
        self.done = False

    def frame(self, names, valid) -> list[str]:
        if self.done or not any(valid):
            return []
        self.done = True
        return stream_marker_lines(list(names), self.streamed, self.marker_set)


class StreamMarkerWatch:
    """Which of the set's markers a live stream stops showing mid-session (a limb hidden, a camera knocked, a
    marker the bridge renamed): `frame(names, seen)` of each marker frame returns, once, a warning naming the
    markers seen before and not in the last `seconds` of frames (with the names on the bus the set does not
    have, as a renamed marker's new name), and a line when they are seen again. The IK fits the rest and holds
    the unseen limb where it was last seen, which is what the segments are learned from meanwhile."""

    MAX_UNKNOWN = 12  # names not in the set kept to be said (a bus of many unlabelled points: the first ones)

    def __init__(self, streamed: list[str], rate: float, seconds: float = 2.0):
        self.streamed, self.seconds = list(streamed), seconds
        self.window = max(1, round(seconds * rate))
        self._known = set(streamed)
        self._last_seen: dict[str, int] = {}
        self._gone: list[str] = []
        self._unknown: list[str] = []
        self._count = 0

    def frame(self, names, seen) -> list[str]:
        count = self._count
        self._count += 1
        for name, visible in zip(names, seen):
            if not visible:
                continue
            if name in self._known:
                self._last_seen[name] = count
            elif len(self._unknown) < self.MAX_UNKNOWN and name not in self._unknown:
                self._unknown.append(name)
        lines = []
        back = [name for name in self._gone if self._last_seen[name] == count]
        if back:
            self._gone = [name for name in self._gone if name not in back]
            lines.append(f"markers seen again: {_listed(back)}")
        gone = [name for name in self.streamed if name in self._last_seen and name not in self._gone
                and count - self._last_seen[name] >= self.window]
        if gone:
            self._gone += gone
            unknown = (f"; the frames name markers the set does not have: {' '.join(self._unknown)} (renamed? "
                       f"--label-map names the set's markers as the stream does)" if self._unknown else "")
            if len(self._gone) == len(self._last_seen):  # (none of them left: one line, not every name)
                lines.append(f"warning: none of the set's markers seen for {self.seconds:g} s ({self.window} "
                             f"frames): the subject out of the volume, or the stream's names changed?{unknown}")
            else:
                lines.append(f"warning: markers of the set not seen for {self.seconds:g} s ({self.window} frames): "
                             f"{_listed(gone)}: the IK holds their links where they were last seen{unknown}")
        return lines


def _listed(names: list[str], most: int = 12) -> str:
    """The names, the first `most` of more and how many there are."""
    return " ".join(names) if len(names) <= most else f"{' '.join(names[:most])} ... ({len(names)} in all)"


class StreamRate:
    """Whether a live stream's frames come at the rate the session was started for (`start --rate`, default
    120 Hz, which the engine's processing rate and every segment's time scale are set from): `frame(number, utime)`
    returns, once, a warning when the frames' own capture times (not their arrival: a replay at another speed
    keeps them) over the first SECONDS of stream give a rate more than TOLERANCE off. The rate is the median of
    the capture time per frame between frames that follow each other, so that a jump of the sender's clock (NTP
    stepping it, a bridge restarted) is one step among many: the span from the first frame made an hour's jump
    within the first second a stream "at 0.008333 Hz", to be started again "with --rate 0.008333". Frames
    without capture times (0, or not moving on) or numbered backwards tell nothing."""

    SECONDS, TOLERANCE = 1.0, 0.05
    MAX_STEPS = 100000  # (a stream whose steps never add up to SECONDS: nothing said)

    def __init__(self, rate: float, again: str = "start again with --rate {rate}"):
        self.rate = rate
        self.again = again  # what to do, {rate} being the stream's
        self._last = None
        # Seconds per frame, between frames that follow each other: the lower half (negated, a max-heap) and the
        # upper half, for the median at each frame without sorting every step so far.
        self._lower: list[float] = []
        self._upper: list[float] = []
        self.done = False

    def _add_step(self, step: float) -> float:
        """The median of the steps so far with `step` (as numpy's: the middle two's mean for an even count)."""
        if self._lower and step > -self._lower[0]:
            heapq.heappush(self._upper, step)
        else:
            heapq.heappush(self._lower, -step)
        if len(self._lower) > len(self._upper) + 1:
            heapq.heappush(self._upper, -heapq.heappop(self._lower))
        elif len(self._upper) > len(self._lower):
            heapq.heappush(self._lower, -heapq.heappop(self._upper))
        if len(self._lower) > len(self._upper):
            return -self._lower[0]
        return (-self._lower[0] + self._upper[0]) / 2

    def frame(self, number: int, utime: int) -> list[str]:
        if self.done:
            return []
        last, self._last = self._last, (number, utime)
        if last is None:
            return []
        frames, seconds = number - last[0], (utime - last[1]) / 1e6
        if frames <= 0 or seconds <= 0:  # (renumbered, the clock stepped back or standing still: no step)
            return []
        step = self._add_step(seconds / frames)
        steps = len(self._lower) + len(self._upper)
        if steps > self.MAX_STEPS:
            self.done = True
            return []
        if steps * step < self.SECONDS:
            return []
        self.done = True
        stream = 1.0 / step
        if abs(stream - self.rate) <= self.TOLERANCE * self.rate:
            return []
        return [f"warning: the stream's frames come at {stream:.4g} Hz by their capture times, and the session "
                f"takes them as {self.rate:g} Hz: its segments and the engine's processing rate are set from that; "
                + self.again.format(rate=f"{stream:.4g}")]


class OptionClash(ValueError):
    """Options that do not go together (a usage error: exit status 2)."""


@dataclasses.dataclass
class MarkerOptions:
    """How marker input is made and solved: C3D files always are markers; with virtual=True joint-angle files
    become virtual markers of the body first (with noise, occlusion), to exercise the IK path."""

    model: str | None = None        # URDF (default: the shipped CMU subject 86 model)
    # A shipped set's name (MARKER_SET_FILES: standard34, cmu41, the plug-in-gait ones) or a TOML file; None: the
    # shipped set a C3D file's labels match best (virtual markers: standard34).
    marker_set: str | None = None
    virtual: bool = False
    noise_mm: float = 0.0
    dropout: float = 0.0
    occlusion_frames: int = 10
    seed: int = 0
    label_map: str | None = None    # TOML with a [labels] table {"C3D label" = "marker name"}
    subject: str | None = None      # a calibrated subject's folder (primctl calibrate): its model and marker set
    up_axis: str = "auto"           # the lab's up axis (UP_AXIS_CHOICES): "auto" is the file's word or the markers'

    def __post_init__(self):
        if self.up_axis not in UP_AXIS_CHOICES:
            raise ConfigError(f"the up axis (--up-axis) must be one of {', '.join(UP_AXIS_CHOICES)}, got "
                              f"{self.up_axis!r}")

    @property
    def chooses_marker_set(self) -> bool:
        """Whether each C3D file gets the shipped set its labels match best (no model or set was named)."""
        return self.model is None and self.marker_set is None and self.subject is None

    def labels(self) -> dict[str, str]:
        if self.label_map is None:
            return {}
        table = read_toml(self.label_map, MarkerSetError).get("labels")
        if not isinstance(table, dict) or not all(isinstance(v, str) for v in table.values()):
            raise MarkerSetError(f"{self.label_map}: a label map is a [labels] table of \"file label\" = \"marker\"")
        return table

    def body(self, names=None):
        """The body the markers are solved on: a calibrated subject's, a named model's, or with `names` (a C3D
        file's marker names after the label map) and no set named, the shipped set they match best."""
        if self.subject is not None:
            if self.model is not None or self.marker_set is not None:
                raise OptionClash(f"{self.subject}: a calibrated subject has its own model and marker set; give "
                                  f"--subject or --model/--marker-set, not both")
            return load_subject(self.subject)
        if self.chooses_marker_set:
            return default_body(choose_marker_set(names) if names is not None else DEFAULT_MARKER_SET)
        if self.model is None:
            self._check_named_set()
            return default_body(self.marker_set)
        if self.marker_set is None:
            raise OptionClash("marker input needs both --model and --marker-set (or neither: the shipped "
                              "CMU model)")
        return load_body(self.model, self.marker_set)

    def stream_names(self, body) -> list[str]:
        """Each of the body's markers by the name a live stream gives it: the label map's label for it, else its
        own name (primd matches a frame's names exactly; names with white space, "Skeleton 001:LFHD", too). An
        entry naming a marker the set lacks, two labels for one marker, an empty label, or one giving a marker
        the name another keeps is refused, naming the label map."""
        labels = self.labels()
        markers = {name.casefold(): name for name in body.marker_names}
        streamed: dict[str, str] = {}
        for label, marker in labels.items():
            own = markers.get(marker.strip().casefold())
            if own is None:
                raise MarkerSetError(f"{self.label_map}: [labels] \"{label}\" = \"{marker}\": the marker set has no "
                                     f"marker {marker} (it has {' '.join(body.marker_names)})")
            if own in streamed:
                raise MarkerSetError(f"{self.label_map}: [labels] \"{streamed[own]}\" and \"{label}\" both name "
                                     f"marker {own}: a marker is one point of the stream")
            if not label.strip():
                raise MarkerSetError(f"{self.label_map}: [labels] \"{label}\" = \"{marker}\": a streamed "
                                     f"marker's name is not empty")
            streamed[own] = label.strip()
        # A label that is another marker's own name, that marker not renamed: two markers of one name on the
        # stream, of which primd would give one the other's point and the other none.
        for own, label in streamed.items():
            other = label if label in body.marker_names else None
            if other is not None and other != own and other not in streamed:
                raise MarkerSetError(f"{self.label_map}: [labels] \"{label}\" = \"{own}\": marker {other} keeps "
                                     f"its own name {other} on the stream, so two markers would be named "
                                     f"{label}; rename {other} too (\"{own}\" = \"{other}\" swaps them)")
        return [streamed.get(name, name) for name in body.marker_names]

    def _check_named_set(self) -> None:
        if self.marker_set not in MARKER_SET_FILES and not os.path.splitext(self.marker_set)[1]:
            raise MarkerSetError(f"--marker-set {self.marker_set}: no shipped marker set of that name (known: "
                                 f"{', '.join(MARKER_SET_FILES)}) and not a .toml file")
