"""Interrupting a pool run in a real process: shared by the engine's and the recorder's tests."""

from __future__ import annotations

import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from owmm_logs.procs import is_alive
from tests.conftest import REPO


def assert_interrupt_stops_busy_workers(script: Path) -> None:
    """Run `script`, whose two pool workers each print ``worker PID`` and then never end, and
    which prints ``interrupted`` when Ctrl-C reaches its run and then waits on stdin: after
    SIGINT both workers are gone at once while the script lives on (a pool that waited for
    its jobs would hang)."""
    proc = subprocess.Popen([sys.executable, str(script)], cwd=REPO, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)
    lines: queue.Queue[str] = queue.Queue()
    assert proc.stdin is not None and proc.stdout is not None
    out = proc.stdout

    def read() -> None:         # only our own lines: a library may print on import
        for line in out:
            if line.split()[:1] in (["worker"], ["interrupted"]):
                lines.put(line)
    threading.Thread(target=read, daemon=True).start()
    try:
        workers = [int(lines.get(timeout=120).split()[1]) for _ in range(2)]
        proc.send_signal(signal.SIGINT)
        assert lines.get(timeout=30).strip() == "interrupted"       # a pool that waited would hang here
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and any(is_alive(w) for w in workers):
            time.sleep(0.05)
        assert not any(is_alive(w) for w in workers)
        assert proc.poll() is None                         # stopped by the run, not by its exit
        proc.stdin.close()
        assert proc.wait(timeout=30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
