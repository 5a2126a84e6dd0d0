"""Readers of motion capture files into joint-angle streams."""

import os

from primctl.mocap.asf import AsfBone, AsfSkeleton, read_asf
from primctl.mocap.amc import Motion, read_amc
from primctl.mocap.bvh import read_bvh
from primctl.mocap.errors import MocapFormatError

__all__ = ["AsfBone", "AsfSkeleton", "Motion", "MocapFormatError", "read_amc", "read_asf", "read_bvh",
           "read_motion"]


def read_motion(path, skeleton=None) -> Motion:
    """A joint-angle recording, by its extension: .amc (.amc.gz) or .bvh."""
    name = os.fspath(path).lower()
    if name.endswith(".bvh"):
        return read_bvh(path)
    return read_amc(path, skeleton=skeleton)
