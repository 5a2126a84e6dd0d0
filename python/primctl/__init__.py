"""primctl: online acquisition and visualization of motion primitives from motion capture.

The public Python API (docs/api.md): Segmenter, learn, Learned, KnowledgeBase, GaussianHMM. They are imported
when first used, so that `primctl --help` and the live engine's processes do not load them; `__version__` (the
C++ core's) too, so that importing the package alone (the `primctl` command's entry point) loads nothing."""

__all__ = ["GaussianHMM", "KnowledgeBase", "Learned", "NotFittedError", "Segmenter", "__version__", "learn"]
_API = {"GaussianHMM", "KnowledgeBase", "Learned", "NotFittedError", "Segmenter", "learn"}


def __getattr__(name: str):
    if name == "__version__":
        from primctl._core import __version__  # noqa: PLC0415 - lazy on purpose: see the module's docstring

        return __version__
    if name in _API:
        from primctl import api  # noqa: PLC0415 - lazy on purpose: see the module's docstring

        return getattr(api, name)
    raise AttributeError(f"module 'primctl' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
