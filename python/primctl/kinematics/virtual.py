"""Virtual markers: real joint-angle recordings turned into marker streams through a body model, with the
imperfections of real capture added on purpose (seeded): noise, occlusion (dropout) and label swaps."""

from __future__ import annotations

import dataclasses

import numpy as np

from primctl.kinematics.body import Body, Configurations, forward


@dataclasses.dataclass
class MarkerStream:
    names: list[str]
    positions: np.ndarray     # (n, M, 3) metres, NaN where occluded
    frame_rate: float
    truth: Configurations     # the configurations the markers were made from

    @property
    def visible(self) -> np.ndarray:
        return np.isfinite(self.positions).all(axis=2)


@dataclasses.dataclass
class Imperfections:
    noise_mm: float = 0.0           # standard deviation of isotropic Gaussian noise, millimetres
    dropout: float = 0.0            # the share of occluded marker samples (expected): in [0, 1)
    occlusion_frames: int = 1       # occlusions last this many frames (they may overlap into longer gaps)
    swaps: float = 0.0              # probability per frame that two markers exchange labels
    seed: int = 0


def occluded(frames: int, markers: int, share: float, length: int, rng: np.random.Generator) -> np.ndarray:
    """Which samples (frames x markers) are occluded: occlusions of `length` frames start independently in each
    frame, at the rate that leaves a sample hidden with probability `share` (a sample is seen when none of the
    `length` occlusions that would cover it starts: (1 - p)^length = 1 - share). The first length - 1 frames,
    which fewer occlusions can reach, are hidden less: the recording starts in view, as a capture that begins
    with the subject standing in the volume does."""
    if not 0.0 <= share < 1.0:
        raise ValueError(f"the share of occluded markers must be in [0, 1), got {share}")
    length = max(1, int(length))
    starts = rng.random((frames, markers)) < 1.0 - (1.0 - share) ** (1.0 / length)
    hidden = np.zeros((frames, markers), dtype=bool)
    for offset in range(length):
        hidden[offset:] |= starts[: frames - offset]
    return hidden


def within_limits(body: Body, configurations: Configurations) -> Configurations:
    """The configurations with every joint clamped into the model's limits. CMU recordings leave the ASF limits
    now and then (forearm twist by up to 100 degrees); a body that respects its limits cannot take such poses,
    so markers meant to be reachable are made from the clamped configuration."""
    lower, upper = np.asarray(body.model.lower_limits), np.asarray(body.model.upper_limits)
    return Configurations(configurations.base_positions, configurations.base_rotations,
                          np.clip(configurations.joints, lower, upper))


def virtual_markers(body: Body, configurations: Configurations, frame_rate: float,
                    imperfections: Imperfections = Imperfections(), clamp: bool = True) -> MarkerStream:
    """Markers of the body in each configuration (clamped into the joint limits unless clamp=False; `truth`
    is then the clamped configuration)."""
    if clamp:
        configurations = within_limits(body, configurations)
    _, markers = forward(body, configurations)
    rng = np.random.default_rng(imperfections.seed)
    positions = markers.copy()
    n, M, _ = positions.shape
    if imperfections.noise_mm > 0:
        positions += rng.normal(0.0, imperfections.noise_mm / 1000.0, positions.shape)
    if imperfections.swaps > 0:
        for frame in np.flatnonzero(rng.random(n) < imperfections.swaps):
            a, b = rng.choice(M, size=2, replace=False)
            positions[frame, [a, b]] = positions[frame, [b, a]]
    if imperfections.dropout > 0:
        positions[occluded(n, M, imperfections.dropout, imperfections.occlusion_frames, rng)] = np.nan
    return MarkerStream(names=body.marker_names, positions=positions, frame_rate=frame_rate, truth=configurations)
