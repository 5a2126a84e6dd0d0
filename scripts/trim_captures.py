"""Makes the real captures bundled in python/primctl/data/c3d/ from the full takes (see the README there):

    .venv/bin/python scripts/trim_captures.py FOLDER_OF_THE_FULL_TAKES

The C3D files keep every parameter and their analog data (primctl.mocap.c3d_file.trim_c3d); the AMC of the
CMU take keeps the same frames as its C3D (the two files' first frames are the same take time, as in the full
pair), byte for byte.
"""

from __future__ import annotations

import argparse
import gzip
import os
import shutil
import sys

from primctl.data import CAPTURES
from primctl.mocap.c3d_file import trim_c3d

# file: frames kept from the start (None: all)
KEPT = {"cmu_135_02.c3d": 1800, "pig_static.c3d": 240, "pig_movement.c3d": None}
AMC = ("cmu_135_02.amc.gz", 1800)
COPIED = ("cmu_135.asf",)


def trim_amc(source, target, frames: int) -> None:
    """The AMC's header and its first `frames` frames, byte for byte (gzip)."""
    with gzip.open(source, "rb") as handle:
        lines = handle.read().splitlines(keepends=True)
    end = next((k for k, line in enumerate(lines) if line.strip() == str(frames + 1).encode()), len(lines))
    with gzip.GzipFile(target, "wb", mtime=0) as handle:
        handle.write(b"".join(lines[:end]))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", help="folder holding the full takes")
    args = parser.parse_args(argv)
    os.makedirs(CAPTURES, exist_ok=True)
    for name, frames in KEPT.items():
        source, target = os.path.join(args.folder, name), CAPTURES / name
        if frames is None:
            shutil.copyfile(source, target)
        else:
            trim_c3d(source, target, frames)
    trim_amc(os.path.join(args.folder, AMC[0]), CAPTURES / AMC[0], AMC[1])
    for name in COPIED:
        shutil.copyfile(os.path.join(args.folder, name), CAPTURES / name)
    for name in sorted(os.listdir(CAPTURES)):
        print(f"{CAPTURES / name}: {os.path.getsize(CAPTURES / name) / 1e6:.2f} MB", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
