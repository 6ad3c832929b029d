"""Reading a file a user or a log names: regular files only (a FIFO would block the
reader for ever, a link loop is not "no such file"), and paths confined to a folder (a
dataset's image path never leads outside the dataset)."""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

from owmm_logs.errors import NotARegularFileError


def regular_file(path: str | os.PathLike[str], what: str = "a file") -> Path:
    """`path` as a Path when it names a regular file (links followed); otherwise a
    FileNotFoundError / NotARegularFileError naming it and the reason (a FIFO would block
    its reader, a link loop is not "no such file")."""
    p = Path(path)
    try:
        st = p.stat()
    except OSError as e:
        if e.errno == errno.ELOOP:
            raise NotARegularFileError(p, "symbolic link loop") from None
        raise
    _require_regular(p, st.st_mode, what)
    return p


def read_regular(path: str | os.PathLike[str], what: str = "a file") -> bytes:
    """The bytes of a regular file. A FIFO, device or folder is refused without blocking
    (it is opened non-blocking and checked before a byte is read)."""
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except OSError as e:
        if e.errno == errno.ELOOP:
            raise NotARegularFileError(p, "symbolic link loop") from None
        if e.errno == errno.EISDIR:
            raise NotARegularFileError(p, f"is a directory, not {what}") from None
        raise
    try:
        _require_regular(p, os.fstat(fd).st_mode, what)
        os.set_blocking(fd, True)
        with os.fdopen(fd, "rb", closefd=False) as f:
            return f.read()
    finally:
        os.close(fd)


def _require_regular(p: Path, mode: int, what: str) -> None:
    if stat.S_ISDIR(mode):
        raise NotARegularFileError(p, f"is a directory, not {what}")
    if not stat.S_ISREG(mode):
        kind = "a FIFO" if stat.S_ISFIFO(mode) else "a socket" if stat.S_ISSOCK(mode) else "a device"
        raise NotARegularFileError(p, f"is {kind}, not a regular file")


def inside(root: Path, rel: str | os.PathLike[str]) -> Path | None:
    """`root / rel` when it resolves (links followed) to a path inside `root`, else None:
    an absolute path, `..` or a link leading out of `root` is refused, never opened."""
    base = root.resolve()
    try:
        path = (base / rel).resolve()
    except (OSError, RuntimeError, ValueError):    # a link loop, a NUL byte
        return None
    return path if path.is_relative_to(base) and path != base else None
