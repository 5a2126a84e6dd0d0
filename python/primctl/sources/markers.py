"""How marker input is made and solved: the body model the markers belong to, how a C3D file's labels are
named, and the imperfections of virtual markers."""

from __future__ import annotations

import dataclasses

from primctl.config import ConfigError
from primctl.kb.store import KnowledgeBaseError
from primctl.kinematics.body import default_body, load_body
from primctl.kinematics.subject import load_subject
from primctl.tomlfile import read_toml


@dataclasses.dataclass
class MarkerOptions:
    """How marker input is made and solved: C3D files always are markers; with virtual=True joint-angle files
    become virtual markers of the body first (with noise, occlusion), to exercise the IK path."""

    model: str | None = None        # URDF (default: the shipped CMU subject 86 model)
    marker_set: str | None = None   # TOML (default: the model's shipped 34 markers)
    virtual: bool = False
    noise_mm: float = 0.0
    dropout: float = 0.0
    occlusion_frames: int = 10
    seed: int = 0
    label_map: str | None = None    # TOML with a [labels] table {"C3D label" = "marker name"}
    subject: str | None = None      # a calibrated subject's folder (primctl calibrate): its model and marker set

    def labels(self) -> dict[str, str]:
        if self.label_map is None:
            return {}
        table = read_toml(self.label_map, ConfigError).get("labels")
        if not isinstance(table, dict) or not all(isinstance(v, str) for v in table.values()):
            raise ConfigError(f"{self.label_map}: a label map is a [labels] table of \"C3D label\" = \"marker\"")
        return table

    def body(self):
        if self.subject is not None:
            if self.model is not None or self.marker_set is not None:
                raise ConfigError(f"{self.subject}: a calibrated subject has its own model and marker set; give "
                                  f"--subject or --model/--marker-set, not both")
            return load_subject(self.subject)
        if self.model is None and self.marker_set is None:
            return default_body()
        if self.model is None or self.marker_set is None:
            raise KnowledgeBaseError("marker input needs both --model and --marker-set (or neither: the shipped "
                                     "CMU model)")
        return load_body(self.model, self.marker_set)
