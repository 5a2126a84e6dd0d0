"""Short pieces of the bundled CMU recordings, for tests that write their own variants of a real AMC file."""

from __future__ import annotations

import gzip
from pathlib import Path


def first_frames(amc_gz: Path, frames: int) -> str:
    """The text of an AMC file (gzip) up to its `frames`-th frame: its header and those frames, as in the file."""
    kept, count = [], 0
    for line in gzip.decompress(Path(amc_gz).read_bytes()).decode().splitlines():
        if line.strip().isdigit():
            count += 1
            if count > frames:
                break
        kept.append(line)
    return "\n".join(kept) + "\n"
