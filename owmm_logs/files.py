"""Small file helpers shared by every writer of results: atomic writes and outputs,
output folder locks, the refusal to replace inputs or existing files, JSON lines."""

from __future__ import annotations

import os
import sys
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from owmm_logs.digest import canonical_json
from owmm_logs.errors import FolderLockedError, OutputExistsError

LOCK_NAME = ".owmm.lock"
PARTIAL_SUFFIX = ".partial"


def write_atomic(path: Path, data: bytes, *, durable: bool = False) -> None:
    """Write `data` to `path` through a temporary file in the same folder and a rename
    (atomic on POSIX): a reader or a crash sees the old file or the new one, never half.
    `durable` also fsyncs the data before the rename (for answers that cost money)."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise TypeError(f"write_atomic takes bytes, not {type(data).__name__}")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, file_mode())
        with named_errors(path), os.fdopen(fd, "wb") as f:
            f.write(data)
            if durable:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


@contextmanager
def named_errors(path: str | os.PathLike[str] | None) -> Iterator[None]:
    """An OSError raised in the block without a file name (a write that found the disk
    full or the file too large) gets `path` as its file name, so that it says which."""
    try:
        yield
    except OSError as e:
        if e.filename is None and path is not None:
            raise OSError(e.errno, e.strerror or str(e), os.fspath(path)) from None
        raise


def json_line(value: Any) -> bytes:
    """One canonical JSON line: the same value always gives the same bytes."""
    return canonical_json(value) + b"\n"


def umask() -> int:
    """The process's umask (read from /proc where there is one: setting it to read it
    is not thread-safe)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """The mode a plain `open(path, "w")` gives a new file: 0o666 less the umask (temporary
    files start at 0o600, which a rename would otherwise keep)."""
    return 0o666 & ~umask()


def refuse_output(path: Path, *, inputs: Iterable[Path] = (), overwrite: bool = False,
                  what: str = "output") -> None:
    """Raise OutputExistsError when writing `path` would replace one of `inputs` (never
    allowed) or an existing file (allowed with `overwrite`)."""
    for src in inputs:
        try:
            if path.exists() and os.path.samefile(path, src):
                raise OutputExistsError(f"{path}: the {what} is an input ({src}); choose another path")
        except OSError:
            continue
    if path.is_dir():
        raise OutputExistsError(f"{path}: is a folder; the {what} must be a file path")
    if path.exists() and not overwrite:
        raise OutputExistsError(f"{path}: already exists; pass --overwrite to replace it")


def partial_path(path: Path) -> Path:
    """A new, unique temporary file beside `path` (created empty, mode from the umask),
    named after it so that a killed writer's remains are recognisable: NAME.XXXX.partial."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f"{path.name}.", suffix=PARTIAL_SUFFIX, dir=path.parent)
    try:
        os.fchmod(fd, file_mode())
    finally:
        os.close(fd)
    return Path(tmp)


def publish(tmp: Path, path: Path, *, overwrite: bool = True) -> None:
    """Rename the complete `tmp` to `path`. Without `overwrite` the rename never replaces
    a file that appeared meanwhile (OutputExistsError, `tmp` kept)."""
    if overwrite:
        os.replace(tmp, path)
        return
    try:
        os.link(tmp, path)              # fails if `path` exists: no check-then-replace race
    except FileExistsError:
        raise OutputExistsError(f"{path}: appeared while it was written; the new file is kept as {tmp}") from None
    except OSError:                     # no hard links on this file system
        if path.exists():
            raise OutputExistsError(f"{path}: appeared while it was written; the new file is kept as {tmp}") from None
        os.replace(tmp, path)
        return
    os.unlink(tmp)


@contextmanager
def atomic_output(path: Path, *, overwrite: bool = True, keep_on_error: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside `path` to write; rename it to `path` when the block
    ends normally. On an exception it is removed (`keep_on_error`: left for salvage)."""
    tmp = partial_path(path)
    try:
        yield tmp
    except BaseException:
        if not keep_on_error:
            tmp.unlink(missing_ok=True)
        raise
    publish(tmp, path, overwrite=overwrite)


@contextmanager
def atomic_folder(path: Path) -> Iterator[Path]:
    """Yield a new temporary folder beside `path` to fill; rename it to `path` (which
    must be absent or an empty folder) when the block ends normally, remove it on an
    exception: a failed or interrupted job leaves no half-written folder behind."""
    import shutil

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=PARTIAL_SUFFIX, dir=path.parent))
    try:
        os.chmod(tmp, folder_mode())
        yield tmp
        if path.is_dir() and not any(path.iterdir()):
            path.rmdir()
        try:
            os.rename(tmp, path)
        except OSError:
            raise OutputExistsError(f"{path}: appeared while it was written; choose a new folder") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def folder_mode() -> int:
    """The mode `mkdir` gives a new folder: 0o777 less the umask."""
    return 0o777 & ~umask()


@contextmanager
def folder_lock(folder: Path) -> Iterator[None]:
    """Hold an exclusive lock on an output folder for the block (FolderLockedError naming
    the holder when another live process has it). The lock dies with its holder: a killed
    run never leaves a stale lock, and child processes that inherit it hold it too."""
    import fcntl

    folder.mkdir(parents=True, exist_ok=True)
    lock = folder / LOCK_NAME
    fd = os.open(lock, os.O_RDWR | os.O_CREAT, file_mode())
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 512, 0).decode("utf-8", "replace").strip() or "another process"
            raise FolderLockedError(f"{folder}: in use by {holder}; wait for it to finish") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()} ({' '.join(_program())})\n".encode(), 0)
        yield
    finally:
        os.close(fd)


def folder_locked(folder: Path) -> str | None:
    """Who holds `folder`'s lock (a live process), or None when nobody does."""
    import fcntl

    try:
        fd = os.open(folder / LOCK_NAME, os.O_RDWR)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return os.pread(fd, 512, 0).decode("utf-8", "replace").strip() or "another process"
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def _program() -> list[str]:
    argv = [Path(sys.argv[0]).name, *sys.argv[1:3]] if sys.argv and sys.argv[0] else ["python"]
    return [a[:60] for a in argv]
