"""Child processes that never outlive their parent: a killed parent takes its replay
workers and its served viewer with it, so nothing keeps writing its outputs."""

from __future__ import annotations

import ctypes
import os
import select
import signal
import sys
import threading
import time
from pathlib import Path

PR_SET_PDEATHSIG = 1
"""prctl(2) option: the signal the kernel sends this process when its parent dies."""
# The C library, loaded once here: a child between fork and exec must not look it up
# (finding a library by name may start a process).
_LIBC = ctypes.CDLL(None, use_errno=True) if sys.platform.startswith("linux") else None


def die_with_parent(parent_pid: int | None = None, poll_s: float = 0.5) -> None:
    """Make the calling (child) process die when process `parent_pid` does (default: its
    parent). Its own parent's death is the kernel's parent-death signal (SIGKILL, Linux);
    a `parent_pid` that is not its parent — the run whose fork server started this worker,
    or a parent that died before this call — is watched by a daemon thread (a pidfd where
    there is one, else polled every `poll_s`), and one already gone ends this process at
    once. Between fork and exec (a `preexec_fn`) only the default is safe: no thread starts."""
    expected = parent_pid if parent_pid is not None else os.getppid()
    if _LIBC is not None:
        _LIBC.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        if os.getppid() == expected:
            return
    _watch(expected, poll_s)


def _watch(pid: int, poll_s: float) -> None:
    """End this process when `pid` exits (already gone: now)."""
    pidfd_open = getattr(os, "pidfd_open", None)
    try:
        fd = pidfd_open(pid) if pidfd_open is not None else None
        if fd is None:
            os.kill(pid, 0)
    except ProcessLookupError:
        os._exit(1)
    except OSError:           # pidfd_open not allowed here (ENOSYS, a sandbox): poll
        fd = None

    def watch() -> None:
        if fd is not None:
            select.select([fd], [], [])        # readable once the process has exited
        else:  # pragma: no cover - no pidfd
            while True:
                try:
                    os.kill(pid, 0)
                except ProcessLookupError:
                    break
                time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, name="owmm-parent-watch", daemon=True).start()


def child_pids(pid: int) -> list[int]:
    """The ids of `pid`'s live children (Linux: read from /proc; elsewhere none)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def is_alive(pid: int) -> bool:
    """Whether process `pid` runs (a zombie, dead but not yet reaped, does not)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except (OSError, IndexError):
        return False
