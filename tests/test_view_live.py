"""`owmm view --serve-web`: a real gRPC server and web viewer on 127.0.0.1, read back by
rerun's own viewer binary saving what it receives."""

from __future__ import annotations

import os
import re
import select
import signal
import socket
import subprocess
import sys
import time
import urllib.parse
import urllib.request
from pathlib import Path

from owmm_logs.reader import EpisodeReader
from replayers.view import entities as E
from tests.view_support import RERUN, read_rrd


def _served_ports(line: str) -> tuple[int, int]:
    """(web, gRPC) ports from `owmm view --serve-web`'s "serving … at URL" line."""
    m = re.search(r"http://127\.0\.0\.1:(\d+)/\?url=(\S+)", line)
    assert m is not None, line
    grpc = urllib.parse.urlsplit(urllib.parse.unquote(m.group(2))).port
    assert grpc is not None, line
    return int(m.group(1)), grpc


def _wait_written(out: Path, timeout: float = 30.0) -> None:
    """Until `out` exists and has stopped growing for two seconds."""
    deadline, size, still = time.monotonic() + timeout, -1, 0
    while still < 4:
        assert time.monotonic() < deadline, f"{out}: nothing (more) received in {timeout:.0f} s"
        time.sleep(0.5)
        now = out.stat().st_size if out.exists() else -1
        still = still + 1 if now == size and now > 0 else 0
        size = now


def _listeners(port: int) -> set[str]:
    """The addresses a TCP socket listens on `port` at (from /proc/net/tcp and tcp6)."""
    out = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            rows = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for row in rows:
            local, state = row.split()[1], row.split()[3]
            addr, hexport = local.split(":")
            if state == "0A" and int(hexport, 16) == port:
                raw = bytes.fromhex(addr)
                out.add(socket.inet_ntop(socket.AF_INET, raw[::-1]) if len(raw) == 4 else
                        socket.inet_ntop(socket.AF_INET6, b"".join(raw[i:i + 4][::-1] for i in range(0, 16, 4))))
    return out


def _line(proc: subprocess.Popen[str], timeout: float = 120.0) -> str:
    """The next line the process prints, waiting at most `timeout` seconds."""
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], timeout)
    assert ready, f"no output in {timeout:.0f} s"
    return proc.stdout.readline()


def _receive(grpc: int, out: Path) -> None:
    """Run the rerun viewer as a client of `grpc`, saving the stream to `out`."""
    client = subprocess.Popen([str(RERUN), "--port", "0", f"rerun+http://127.0.0.1:{grpc}/proxy",
                               "--save", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_written(out)
    finally:
        client.terminate()
        client.wait(timeout=10)


def test_serve_web_streams_the_recording_and_the_layout(synthetic_log: Path, tmp_path: Path) -> None:
    proc = subprocess.Popen([sys.executable, "-m", "owmm_cli", "view", str(synthetic_log), "--serve-web",
                             "--web-port", "0", "--grpc-port", "0"],       # the server binds, and says which
                            stdout=subprocess.PIPE, stderr=(tmp_path / "server.err").open("w"), text=True)
    try:
        line = _line(proc)
        web, grpc = _served_ports(line)
        assert 0 not in (web, grpc) and web != grpc
        assert _listeners(web) == _listeners(grpc) == {"127.0.0.1"}     # loopback only, unless --bind
        with urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=10) as page:
            assert page.status == 200 and b"<html" in page.read(4096).lower()
        out = tmp_path / "live.rrd"
        _receive(grpc, out)
        rec = read_rrd(out, ours=False)     # the viewer's own save of what it received
        with EpisodeReader(synthetic_log) as r:
            assert rec.recording_id == r.episode.episode_id
            steps = len(r)
        assert len(rec[E.EGO_RGB].rows_on("step", "EncodedImage:blob")) == steps
        assert {"/viewport", "/time_panel"} <= rec.blueprint_entities
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            code = proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise
    assert code == 0, (tmp_path / "server.err").read_text()


def test_a_port_in_use_is_one_line_exit_2(synthetic_log: Path) -> None:
    with socket.socket() as busy:
        busy.bind(("0.0.0.0", 0))
        busy.listen()
        port = busy.getsockname()[1]
        proc = subprocess.run([sys.executable, "-m", "owmm_cli", "view", str(synthetic_log), "--serve-web",
                               "--web-port", "0", "--grpc-port", str(port)],
                              capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [f"owmm: error: cannot serve the viewer: the gRPC port {port} is in use"]


def test_spawned_viewer_receives_the_recording(synthetic_log: Path, tmp_path: Path) -> None:
    """`--spawn`'s sink with a headless viewer that saves what it is sent."""
    from replayers.view import SpawnSink, export

    out = tmp_path / "spawned.rrd"
    sink = SpawnSink(port=0, headless=True, viewer_args=["--save", str(out)])    # the viewer binds, we read it back
    try:
        report = export(synthetic_log, sink)
        assert sink.port != 0
        _wait_written(out)
    finally:
        if sink.pid is not None:
            os.killpg(sink.pid, signal.SIGTERM)    # the viewer's process group
    rec = read_rrd(out, ours=False)     # the viewer's own save of what it received
    assert rec.recording_id == report.recording_id
    assert len(rec[E.EGO_RGB].rows_on("step", "EncodedImage:blob")) == report.steps
    assert "/viewport" in rec.blueprint_entities
