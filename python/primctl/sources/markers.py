"""How marker input is made and solved: the body model the markers belong to and its marker set (named, or
the preset a C3D file's labels match best), how a C3D file's labels are named, which lab axis points up, and
the imperfections of virtual markers."""

from __future__ import annotations

import dataclasses
import os

from primctl.config import ConfigError
from primctl.kinematics.body import MARKER_SET_FILES, default_body, load_body
from primctl.kinematics.lab_frame import UP_AXIS_CHOICES
from primctl.kinematics.markerset import DEFAULT_MARKER_SET, MarkerSetError, choose_marker_set
from primctl.kinematics.subject import load_subject
from primctl.tomlfile import read_toml


class OptionClash(ValueError):
    """Options that do not go together (a usage error: exit status 2)."""


@dataclasses.dataclass
class MarkerOptions:
    """How marker input is made and solved: C3D files always are markers; with virtual=True joint-angle files
    become virtual markers of the body first (with noise, occlusion), to exercise the IK path."""

    model: str | None = None        # URDF (default: the shipped CMU subject 86 model)
    # A shipped set's name (MARKER_SET_FILES: standard34, cmu41, plug-in-gait) or a TOML file; None: the shipped
    # set a C3D file's labels match best (virtual markers: standard34).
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
            raise ConfigError(f"the up axis (--up-axis) must be one of {', '.join(UP_AXIS_CHOICES)}, got {self.up_axis!r}")

    @property
    def chooses_marker_set(self) -> bool:
        """Whether each C3D file gets the shipped set its labels match best (no model or set was named)."""
        return self.model is None and self.marker_set is None and self.subject is None

    def labels(self) -> dict[str, str]:
        if self.label_map is None:
            return {}
        table = read_toml(self.label_map, MarkerSetError).get("labels")
        if not isinstance(table, dict) or not all(isinstance(v, str) for v in table.values()):
            raise MarkerSetError(f"{self.label_map}: a label map is a [labels] table of \"C3D label\" = \"marker\"")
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

    def _check_named_set(self) -> None:
        if self.marker_set not in MARKER_SET_FILES and not os.path.splitext(self.marker_set)[1]:
            raise MarkerSetError(f"--marker-set {self.marker_set}: no shipped marker set of that name (known: "
                                 f"{', '.join(MARKER_SET_FILES)}) and not a .toml file")
