"""Readers of motion capture files into joint-angle streams."""

import os

from primctl.mocap.asf import AsfBone, AsfSkeleton, read_asf
from primctl.mocap.amc import CMU_FRAME_RATE, Motion, read_amc
from primctl.mocap.bvh import read_bvh
from primctl.mocap.errors import MocapFormatError

__all__ = ["AsfBone", "AsfSkeleton", "CMU_FRAME_RATE", "Motion", "MocapFormatError", "is_amc", "read_amc", "read_asf",
           "read_bvh", "read_motion"]


# What primctl opens, by extension (sources/ opens the markers and the bus recordings before read_motion).
RECORDING_EXTENSIONS = ".amc, .amc.gz, .bvh, .c3d, .trc (and .mcap, .lcmlog for a recording of the bus)"
# The names a recording of the bus is opened by (anything else is a motion capture file).
BUS_RECORDING_SUFFIXES = (".mcap", ".lcmlog")


def is_amc(path) -> bool:
    """Whether a recording is an AMC file (.amc, .amc.gz), which does not say its frame rate."""
    return os.fspath(path).lower().endswith((".amc", ".amc.gz"))


def read_motion(path, skeleton=None, frame_rate: float | None = None) -> Motion:
    """A joint-angle recording, by its extension: .amc (.amc.gz) or .bvh; any other is refused (MocapFormatError)
    rather than parsed as AMC, which fails deep inside with a complaint about AMC. frame_rate: an AMC file's (it
    does not say it; default CMU's 120 Hz); a BVH file says its own."""
    name = os.fspath(path).lower()
    if name.endswith(".bvh"):
        return read_bvh(path)
    if is_amc(path):
        return read_amc(path, skeleton=skeleton, frame_rate=CMU_FRAME_RATE if frame_rate is None else frame_rate)
    if name.endswith((".c3d", ".trc")):
        raise MocapFormatError(os.fspath(path), None, f"{name.rsplit('.', 1)[1].upper()} markers: this command "
                                                      f"reads joint angles (.amc, .amc.gz, .bvh)")
    if name.endswith(BUS_RECORDING_SUFFIXES):
        raise MocapFormatError(os.fspath(path), None, "a recording of the bus (MCAP, LCM log), not a motion capture "
                                                      "file: replay it into the engine with primctl start --source")
    extension = os.path.splitext(name)[1]
    raise MocapFormatError(os.fspath(path), None, f"primctl reads recordings by their extension: "
                                                  f"{RECORDING_EXTENSIONS}; "
                                                  + (f"'{extension}' is none of them" if extension else
                                                     "this name has none"))
