"""Which TCP ports a process listens on, so that a server started on port 0 (any free
port) can say which one it got: rerun-sdk binds port 0 as asked but reports neither the
port it bound nor, for its gRPC server, a URI with it.

Read from Linux's /proc (the process's socket descriptors and the kernel's TCP tables);
elsewhere no port is found and the caller says so.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

_LISTEN = "0A"   # TCP_LISTEN in /proc/net/tcp's `st` column


def _socket_inodes(pid: str) -> set[str]:
    fds = Path("/proc") / pid / "fd"
    out: set[str] = set()
    try:
        names = os.listdir(fds)
    except OSError:
        return out
    for name in names:
        try:
            target = os.readlink(fds / name)
        except OSError:
            continue
        if target.startswith("socket:["):
            out.add(target[len("socket:["):-1])
    return out


def listening_ports(pid: str = "self") -> set[int]:
    """The TCP ports (IPv4 and IPv6) process `pid` listens on; empty where /proc is not."""
    inodes = _socket_inodes(pid)
    ports: set[int] = set()
    for table in ("tcp", "tcp6"):
        try:
            rows = (Path("/proc") / pid / "net" / table).read_text().splitlines()[1:]
        except OSError:
            continue
        for row in rows:
            f = row.split()
            if len(f) > 9 and f[3] == _LISTEN and f[9] in inodes:
                ports.add(int(f[1].rsplit(":", 1)[1], 16))
    return ports


def _process_tree(pid: int) -> list[int]:
    """`pid` and its descendants (a spawned viewer may run its native binary as a child)."""
    out = [pid]
    try:
        tasks = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return out
    for task in tasks:
        try:
            children = Path(f"/proc/{pid}/task/{task}/children").read_text().split()
        except OSError:
            continue
        for child in children:
            out += _process_tree(int(child))
    return out


def process_tree_port(pid: int, timeout_s: float = 10.0) -> int | None:
    """The one TCP port process `pid` or a descendant of it listens on, waiting up to
    `timeout_s` for it; None when none (or more than one) shows up."""
    deadline = time.monotonic() + timeout_s
    while True:
        ports = set().union(*(listening_ports(str(p)) for p in _process_tree(pid)))
        if len(ports) == 1:
            return ports.pop()
        if time.monotonic() >= deadline:
            return None
        time.sleep(0.05)
