"""Readers of motion capture files into joint-angle streams."""

from primctl.mocap.asf import AsfBone, AsfSkeleton, read_asf
from primctl.mocap.amc import Motion, read_amc
from primctl.mocap.errors import MocapFormatError

__all__ = ["AsfBone", "AsfSkeleton", "Motion", "MocapFormatError", "read_amc", "read_asf"]
