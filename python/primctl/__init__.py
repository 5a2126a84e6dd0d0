"""primctl: online acquisition and visualization of motion primitives from motion capture."""

from primctl._core import __version__

__all__ = ["__version__"]
