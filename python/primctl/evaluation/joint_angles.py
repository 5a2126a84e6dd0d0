"""Joint angles of a marker fit against a reference fit of the same take (e.g. the AMC a lab's own software
made from the C3D): aligned in time by cross-correlating one angle, compared channel by channel in degrees.
A ball joint's Euler angles (rz, ry, rx) have two branches for one rotation, (rz, ry, rx) and
(rz + 180, 180 - ry, rx + 180): each frame is compared on the reference's branch closer to the fit."""

from __future__ import annotations

import numpy as np

# Joint groups of the CMU skeleton, as the figures are given.
GROUPS = {"leg": ("lfemur", "ltibia", "lfoot", "rfemur", "rtibia", "rfoot"),
          "arm": ("lhumerus", "lradius", "lwrist", "rhumerus", "rradius", "rwrist"),
          "spine": ("lowerback", "upperback", "thorax")}


def best_lag(reference: np.ndarray, fitted: np.ndarray, max_lag: int = 120) -> int:
    """The shift s maximising the correlation of reference[t + s] with fitted[t]."""
    best, lag = -np.inf, 0
    for shift in range(-max_lag, max_lag + 1):
        a, b = reference[max(shift, 0):], fitted[max(-shift, 0):]
        k = min(len(a), len(b))
        if k < 10:
            continue
        c = np.corrcoef(a[:k], b[:k])[0, 1]
        if c > best:
            best, lag = c, shift
    return lag


def _signed(d):
    return (d + 180.0) % 360.0 - 180.0


def signed_differences(reference: np.ndarray, fitted: np.ndarray) -> np.ndarray:
    """reference - fitted (degrees, frames in rows, one column per DOF of one joint) within [-180, 180), a ball
    joint's three columns (rz, ry, rx) on the reference's branch closer to the fit in each frame."""
    signed = _signed(reference - fitted)
    if reference.shape[1] == 3:
        other = reference + np.array([180.0, 0.0, 180.0])
        other[:, 1] = 180.0 - reference[:, 1]
        signed_other = _signed(other - fitted)
        closer = np.abs(signed_other).sum(axis=1) < np.abs(signed).sum(axis=1)
        signed[closer] = signed_other[closer]
    return signed


def angle_differences(reference_channels: list[str], reference_deg: np.ndarray, joint_names: list[str],
                      fitted_deg: np.ndarray, align_channel: str = "ltibia.rx", groups=GROUPS,
                      together: str | None = None):
    """({group: median absolute difference}, {joint: median}, lag, {joint: (constant, varying)}): the fit's joints
    `<bone>_<dof>` against the reference's channels `<bone>.<dof>` (both in degrees, frames in rows), aligned on
    `align_channel`. constant is the median of the signed difference (reference - fit: a frame or zero-pose
    convention, a marker placed where the other fit does not put it), varying the median absolute difference
    once that is taken away (what differs with the motion). together: also the median over every group's channels
    together, under that name."""
    column = {name: k for k, name in enumerate(reference_channels)}
    joint = {name: k for k, name in enumerate(joint_names)}
    lag = best_lag(reference_deg[:, column[align_channel]], fitted_deg[:, joint[align_channel.replace(".", "_")]])
    A, B = reference_deg[max(lag, 0):], fitted_deg[max(-lag, 0):]
    k = min(len(A), len(B))
    A, B = A[:k], B[:k]
    per_joint, per_group, split, everything = {}, {}, {}, []
    for group, bones in groups.items():
        pooled = []
        for bone in bones:
            dofs = [d for d in ("rz", "ry", "rx") if f"{bone}_{d}" in joint and f"{bone}.{d}" in column]
            if not dofs:
                continue
            x = np.stack([A[:, column[f"{bone}.{d}"]] for d in dofs], axis=1)
            y = np.stack([B[:, joint[f"{bone}_{d}"]] for d in dofs], axis=1)
            signed = signed_differences(x, y)
            d = np.abs(signed)
            for i, dof in enumerate(dofs):
                per_joint[f"{bone}_{dof}"] = float(np.median(d[:, i]))
                constant = float(np.median(signed[:, i]))
                split[f"{bone}_{dof}"] = (constant, float(np.median(np.abs(_signed(signed[:, i] - constant)))))
                pooled.append(d[:, i])
        per_group[group] = float(np.median(np.concatenate(pooled))) if pooled else float("nan")
        everything += pooled
    if together:
        per_group[together] = float(np.median(np.concatenate(everything))) if everything else float("nan")
    return per_group, per_joint, lag, split
