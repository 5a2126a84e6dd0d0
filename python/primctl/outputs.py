"""Files primctl writes appear whole or not at all.

`atomic_output(path)` writes to a temporary file in the destination's folder (`.<name>.<random>.tmp.<ext>`) and
renames it over the destination (os.replace, atomic on one file system) only when the block ends without an
error. On an error (or Ctrl-C) the temporary file is removed, the destination is untouched (an existing one keeps
its old content, a new one does not appear) and folders made for it are removed again if they stayed empty. A
reader never sees a half-written file. The new file gets the old one's permissions, or the usual ones (0666 less
the umask) for a new one; a symbolic link as destination is followed (its target is replaced, not the link). A
destination that is a device or a FIFO (/dev/null, a named pipe) is written to directly, never replaced.
`overlapping()` finds an output that is also an input and `check_writable()` one that cannot be written (the CLI
refuses both before any work). `special_file()` says what an input that is a FIFO, a device or a socket is (the CLI
and the knowledge base refuse them: reading one waits for a writer, or never ends).
"""

from __future__ import annotations

import contextlib
import errno
import os
import stat
import tempfile


class OutputError(OSError):
    """An output cannot be written; the message names it and says why (the file is left as it was)."""

    def __init__(self, path: str, error: OSError):
        super().__init__(f"{path}: cannot be written ({error.strerror or error}); it is left as it was")
        self.path, self.cause = path, error  # (errno and filename stay unset: str() is the message above)


# Errors of the writes themselves, inside the block: the output's fault, not the caller's.
_WRITE_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EIO, errno.EROFS)


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _make_folders(folder: str) -> list[str]:
    """Makes the missing folders of `folder`; returns those it made, deepest first."""
    made = []
    while folder and not os.path.isdir(folder):
        made.append(folder)
        parent = os.path.dirname(folder)
        if parent == folder:
            break
        folder = parent
    mine = []
    try:
        for f in reversed(made):
            try:
                os.mkdir(f)
                mine.insert(0, f)
            except FileExistsError:  # another process made it meanwhile: not ours to remove
                if not os.path.isdir(f):
                    raise
    except OSError:
        _remove_folders(mine)
        raise
    return mine


@contextlib.contextmanager
def atomic_output(path, mode: str | None = "w", **open_options):
    """Yields a file open for writing (`mode` "w" or "wb", open_options such as newline= go to open()), or with
    mode=None the temporary file's name, for writers that open it themselves; see the module's docstring."""
    path = os.fspath(path)
    if mode is not None and ("r" in mode or "a" in mode or "+" in mode):
        raise ValueError(f"atomic_output writes new files, not mode {mode!r}")
    destination, kind = _destination(path)
    if kind is not None and not stat.S_ISREG(kind):
        # A device or a FIFO (/dev/null, /dev/stdout, a pipe a reader waits on) is written to as it is: replacing
        # it by a regular file would destroy it (as root, /dev/null itself).
        yield from _write_in_place(path, destination, mode, open_options)
        return
    folder = os.path.dirname(os.path.abspath(destination))
    name = os.path.basename(destination)
    made = []
    try:
        made = _make_folders(folder)
        # The destination's extension last, for writers that choose the format by the name.
        fd, temporary = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp" + os.path.splitext(name)[1], dir=folder)
    except OSError as error:
        _remove_folders(made)
        raise OutputError(path, error) from None
    ours = True  # whether a failure now is of the output's own steps (not of the caller's block)
    try:
        try:
            permissions = os.stat(destination).st_mode & 0o7777
        except FileNotFoundError:
            permissions = 0o666 & ~_umask()
        os.fchmod(fd, permissions)
        if mode is None:
            os.close(fd)
            fd = -1
            ours = False
            yield temporary
            ours = True
        else:
            with os.fdopen(fd, mode, **open_options) as handle:
                fd = -1
                ours = False
                yield handle
                ours = True
                handle.flush()
                os.fsync(handle.fileno())
        if mode is None:
            with open(temporary, "rb+") as written:
                os.fsync(written.fileno())
        os.replace(temporary, destination)
    except BaseException as error:
        if fd >= 0:
            os.close(fd)
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        _remove_folders(made)
        if isinstance(error, OSError) and not isinstance(error, OutputError) and \
                (ours or error.errno in _WRITE_ERRNOS):
            raise OutputError(path, error) from None
        raise


def _destination(path: str) -> tuple[str, int | None]:
    """The file an output replaces (a symbolic link's target) and its st_mode (None: not made yet); OutputError
    for a folder."""
    try:
        kind = os.stat(path).st_mode  # (through links: /dev/stdout is a link to the process's pipe or terminal)
    except OSError:
        kind = None
    if kind is not None and not stat.S_ISREG(kind) and not stat.S_ISDIR(kind):
        return path, kind  # a device or a pipe, written in place through the name given (its link's target, such
        # as pipe:[N] under /proc, is no path)
    destination = os.path.realpath(path) if os.path.islink(path) else path
    try:
        kind = os.stat(destination).st_mode
    except OSError:
        kind = None
    if kind is not None and stat.S_ISDIR(kind):
        raise OutputError(path, IsADirectoryError(errno.EISDIR, "it is a folder"))
    return destination, kind


def check_writable(path) -> None:
    """OutputError, as atomic_output would raise it, for an output that cannot be written: a folder, one whose
    folder cannot be made (a file is in the way) or takes no new file (read-only). Checked before any work, so
    that a long run does not end unable to write what it made."""
    path = os.fspath(path)
    destination, kind = _destination(path)
    if kind is not None and not stat.S_ISREG(kind):  # a device or a FIFO, written in place
        return
    folder = os.path.dirname(os.path.abspath(destination))
    while not os.path.exists(folder) and os.path.dirname(folder) != folder:
        folder = os.path.dirname(folder)
    if not os.path.isdir(folder):
        raise OutputError(path, NotADirectoryError(errno.ENOTDIR, f"{folder} is not a folder"))
    if not os.access(folder, os.W_OK | os.X_OK):  # (False on a read-only file system too, even for root)
        system = bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
        raise OutputError(path, PermissionError(errno.EROFS if system else errno.EACCES,
                                                f"read-only{' file system' if system else ''}: no file can be "
                                                f"made in {folder}"))


def _write_in_place(path: str, destination: str, mode: str | None, open_options):
    if mode is None:
        yield destination
        return
    try:
        handle = open(destination, mode, **open_options)
    except OSError as error:
        raise OutputError(path, error) from None
    ours = False  # (as in atomic_output: the close, which writes what is buffered, is the output's own step)
    try:
        with handle:
            yield handle
            ours = True
    except OSError as error:
        if not isinstance(error, OutputError) and (ours or error.errno in _WRITE_ERRNOS):
            raise OutputError(path, error) from None
        raise


def _remove_folders(made: list[str]) -> None:
    for f in made:  # deepest first; only those that stayed empty
        with contextlib.suppress(OSError):
            os.rmdir(f)


def same_file(a, b) -> bool:
    """Whether paths a and b name one file, existing or not (symbolic links and `..` resolved; hard links and
    bind mounts of an existing file found by comparing device and inode)."""
    a, b = os.fspath(a), os.fspath(b)
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def overlapping(inputs, outputs) -> tuple[str, str, str, str, str] | None:
    """The first clash of an output with an input or with another output, as (output's label, output, other's
    label, other, "input" or "output"); None if there is none. inputs and outputs are (label, path) pairs, a
    None path is skipped."""
    inputs = [(label, os.fspath(p)) for label, p in inputs if p is not None]
    outputs = [(label, os.fspath(p)) for label, p in outputs if p is not None]
    for k, (label, out) in enumerate(outputs):
        for other_label, source in inputs:
            if same_file(out, source):
                return label, out, other_label, source, "input"
        for other_label, other in outputs[k + 1:]:
            if same_file(out, other):
                return label, out, other_label, other, "output"
    return None


def special_file(path) -> str | None:
    """What a path that exists and is neither a regular file nor a folder is ("a FIFO", "a device", "a socket"):
    opening one to read it waits for a writer, or reads without end. None otherwise (None too for no path)."""
    if path is None:
        return None
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):
        return None
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return None


def exact(value) -> str:
    """A number as the shortest text that reads back as the same double: a value held at a robot joint's bound, or
    a step at its velocity limit, stays within the URDF's limits for whoever reads the file (six decimals put
    TALOS's hip at -0.349066, past its bound -0.349065850399, and Romeo's hip yaw 0.04 % past its 0.32 rad/s), and
    a time column gives back its frame rate (four decimals at 30 Hz: 30.03 Hz)."""
    return repr(float(value))
