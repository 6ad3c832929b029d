"""Child processes that never outlive their parent: a killed parent takes its replay
workers and its served viewer with it, so nothing keeps writing its outputs."""

from __future__ import annotations

import ctypes
import os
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
    """Make the calling (child) process die when its parent does: on Linux the kernel's
    parent-death signal (SIGKILL), elsewhere a daemon thread that watches the parent id.
    `parent_pid` is the parent's id as the parent knew it (checked once, for a parent
    that died before this call)."""
    expected = parent_pid if parent_pid is not None else os.getppid()
    if _LIBC is not None:
        _LIBC.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        if os.getppid() != expected:       # the parent died before the signal was armed
            os._exit(1)
        return

    def watch() -> None:      # pragma: no cover - non-Linux
        while os.getppid() == expected:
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
