"""Where a view goes: an .rrd file, a spawned native viewer, or a web viewer.

Every sink opens a recording stream (``rr.RecordingStream``) for the recording id, with the
blueprint as its default; the exporter sends the same data to each. The viewers are
rerun-sdk's own `rerun` binary, started through its command line.
"""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Protocol

import rerun as rr
import rerun.blueprint as rrb

from owmm_logs.files import partial_path, publish, refuse_output
from owmm_logs.procs import die_with_parent
from replayers.view.errors import OutputError, ViewerError
from replayers.view.ids import APPLICATION_ID
from replayers.view.ports import process_tree_port

Recording = rr.RecordingStream


def new_recording(recording_id: str, *, timed_batches: bool = True) -> Recording:
    """A recording stream of its own (not the process's default one). Its properties (the
    name, the episode) are sent by the exporter: the SDK's own would add a wall-clock start time.

    `timed_batches` False: the SDK's micro-batcher never flushes on its own (its default
    flushes logged rows every 200 ms, so a busy machine cuts other chunks and `rerun rrd
    compare` tells two exports of one log apart); rows then go out when the exporter
    flushes, after a fixed amount of data, so the same log gives the same chunks."""
    batcher = None if timed_batches else rr.ChunkBatcherConfig.NEVER()
    return rr.RecordingStream(APPLICATION_ID, recording_id=recording_id, send_properties=False,
                              batcher_config=batcher)


class Sink(Protocol):
    """A destination: `open` gives the stream the exporter sends to, `close` ends it
    (`ok` False after a failure: a file sink then leaves nothing behind; `failure`: the
    SDK's error when the destination itself failed mid-way, which `close` reports as ours)."""

    def open(self, recording_id: str, blueprint: rrb.Blueprint) -> Recording: ...

    def close(self, rec: Recording, recording_id: str, ok: bool, failure: BaseException | None = None) -> None: ...


@dataclass
class FileSink:
    """Save to `path`, written beside it first (a unique ``NAME.XXXX.partial``: two exports
    to one path never write one file) and renamed into place when complete. The file
    carries rerun's footer (its chunk index: `rerun rrd verify`, random access)."""
    path: Path
    inputs: Sequence[Path] = ()      # files the view reads: never replaced
    partial: Path | None = field(default=None, init=False)    # the file being written, while open

    def open(self, recording_id: str, blueprint: rrb.Blueprint) -> Recording:
        if self.path.is_dir():
            raise OutputError(f"{self.path}: is a directory, not an .rrd file")
        refuse_view_output(self.path, self.inputs)
        try:
            self.partial = partial_path(self.path)
        except OSError as e:
            raise OutputError(f"{self.path}: cannot write ({e.strerror or e})") from None
        rec = new_recording(recording_id, timed_batches=False)     # a file: the same chunks on every run
        try:
            rec.save(self.partial, default_blueprint=blueprint)
        except Exception as e:  # noqa: BLE001 - the SDK reports a file it cannot open as RuntimeError
            _quietly_disconnect(rec)
            self._drop()
            raise OutputError(f"{self.path}: cannot write ({_first_line(e)})") from None
        return rec

    def _drop(self) -> None:
        if self.partial is not None:
            self.partial.unlink(missing_ok=True)
            self.partial = None

    def close(self, rec: Recording, recording_id: str, ok: bool, failure: BaseException | None = None) -> None:
        partial = self.partial
        assert partial is not None, "close() of a FileSink that is not open"
        try:
            if failure is not None:
                raise failure
            rec.flush()
            rec.disconnect()      # writes the footer and closes the file
        except Exception as e:  # noqa: BLE001 - the SDK reports a failed write (disk full…) as RuntimeError
            why = _write_failure(partial) or _first_line(e)
            _quietly_disconnect(rec)
            self._drop()
            if not ok and failure is None:
                return          # the export's own error is the one to report
            raise OutputError(f"{self.path}: cannot write ({why})") from None
        except BaseException:   # interrupted while the last of it is written: nothing left behind
            _quietly_disconnect(rec)
            self._drop()
            raise
        if not ok:
            self._drop()
            return
        # Renaming over an existing file makes ext4 write the new file's data out first
        # (auto_da_alloc: ~60 ms per 160 MB). A view is derived data, regenerated from its
        # log at will, so the old one goes first and nothing waits for the disk: the path
        # never holds a partly written file while this runs, though a power loss right after
        # may leave it short, as it may any file not yet written out. The path is checked
        # again: what appeared there meanwhile (the log, a non-.rrd file) is not replaced.
        try:
            refuse_view_output(self.path, self.inputs)
        except BaseException:
            self._drop()
            raise
        self.path.unlink(missing_ok=True)
        publish(partial, self.path)
        self.partial = None


def _quietly_disconnect(rec: Recording) -> None:
    try:
        rec.disconnect()
    except Exception:  # noqa: BLE001 - already failed; the first error is the one reported
        pass


def _live_failure(failure: BaseException | None) -> None:
    if failure is not None:
        raise ViewerError(f"the viewer stopped taking the data ({_first_line(failure)})") from None


def refuse_view_output(path: Path, inputs: Sequence[Path]) -> None:
    """An .rrd output never replaces an input, nor an existing file that is not an .rrd
    (a recording is derived data: an existing .rrd is replaced)."""
    refuse_output(path, inputs=inputs, overwrite=True, what="recording")
    if path.exists() and path.suffix != ".rrd":
        raise OutputError(f"{path}: exists and is not an .rrd file; refusing to replace it")


def _write_failure(path: Path) -> str | None:
    """Why a write to `path` fails now (no space left, file too large…), found by trying
    one more block: the SDK's own error names only its writer thread."""
    try:
        with open(path, "ab") as f:
            f.write(bytes(1 << 16))
            f.flush()
            os.fsync(f.fileno())
    except OSError as e:
        return e.strerror or str(e)
    return None


def _first_line(e: BaseException) -> str:
    lines = [ln.strip() for ln in str(e).splitlines() if ln.strip()]
    return lines[0] if lines else type(e).__name__


def viewer_executable() -> str | None:
    """The `rerun` viewer installed with this Python's rerun-sdk (a virtual environment's
    scripts need not be on PATH), else None to let rerun search PATH."""
    here = Path(sys.executable).parent / ("rerun.exe" if os.name == "nt" else "rerun")
    return str(here) if here.is_file() else None


def server_executable() -> str:
    """The native `rerun` binary of rerun-sdk's CLI package (its `rerun` script is a
    Python wrapper that would outlive a stop as a second process), else the script."""
    import importlib.util

    spec = importlib.util.find_spec("rerun_cli")
    for folder in (spec.submodule_search_locations or []) if spec is not None else []:
        native = Path(folder) / ("rerun.exe" if os.name == "nt" else "rerun")
        if native.is_file() and os.access(native, os.X_OK):
            return str(native)
    return viewer_executable() or "rerun"


@dataclass
class SpawnSink:
    """Stream to a native viewer spawned for it (rerun-sdk's `rerun` viewer, run as its own
    process group that outlives us; `headless`: no window, `viewer_args`: more of its
    command-line options). A port of 0 lets the viewer pick a free one; `open` puts the one
    it bound in `port`."""
    port: int = 9876
    headless: bool = False
    viewer_args: Sequence[str] = ()
    pid: int | None = None            # the viewer's process, once spawned

    def open(self, recording_id: str, blueprint: rrb.Blueprint) -> Recording:
        rec = new_recording(recording_id)
        # rerun-sdk's own `rr.spawn` settings: the viewer may use 75% of memory, its gRPC server 1 GiB.
        args = [server_executable(), "--port", str(self.port), "--memory-limit", "75%",
                "--server-memory-limit", GRPC_MEMORY_LIMIT, *(["--headless"] if self.headless else []),
                *self.viewer_args]
        try:     # start it, see that it listens, then connect: a viewer that died gets no stream
            proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL, start_new_session=True)
        except OSError as e:    # no viewer binary
            raise ViewerError(f"cannot start the Rerun viewer ({e.strerror or e})") from None
        self.pid = proc.pid
        if self.port == 0:
            bound = process_tree_port(self.pid)
            if bound is None:
                raise ViewerError("the Rerun viewer started for port 0 did not show which port it bound; give a port")
            self.port = bound
        if not _listening(self.port, proc=proc, wait_s=START_S):
            raise ViewerError(f"the Rerun viewer did not start (nothing listens on port {self.port}; "
                              "is there a display?)")
        rec.connect_grpc(f"rerun+http://127.0.0.1:{self.port}/proxy", default_blueprint=blueprint)
        return rec

    def close(self, rec: Recording, recording_id: str, ok: bool, failure: BaseException | None = None) -> None:
        _live_failure(failure)
        _flush_live(rec)
        rec.disconnect()     # the viewer has it all; nothing left to send


@dataclass
class WebSink:
    """Serve the recording over gRPC and a web viewer connected to it (until `stop`), both
    on `bind` only: 127.0.0.1 by default, another address (``0.0.0.0``: every interface)
    when asked. The server is rerun's own viewer binary run as `rerun --serve-web --bind`
    (the SDK's in-process servers always listen on every interface); it dies with us. A port
    of 0 means any free port: the server says which it bound, and `open` puts them in
    `web_port`, `grpc_port` and `url`."""
    web_port: int = 9090
    grpc_port: int = 9876
    bind: str = "127.0.0.1"
    url: str = ""
    pid: int | None = None            # the server's process, once started
    _proc: subprocess.Popen[bytes] | None = field(default=None, init=False, repr=False)

    @property
    def host(self) -> str:
        """Where this machine reaches the server (a wildcard bind is reached on loopback)."""
        return "127.0.0.1" if self.bind in ("0.0.0.0", "", "::") else self.bind

    def open(self, recording_id: str, blueprint: rrb.Blueprint) -> Recording:
        for what, port in (("web", self.web_port), ("gRPC", self.grpc_port)):
            if port != 0 and not _free(port, self.bind):
                raise ViewerError(f"cannot serve the viewer: the {what} port {port} is in use")
        rec = new_recording(recording_id)
        args = [server_executable(), "--serve-web", "--bind", self.bind, "--port", str(self.grpc_port),
                "--web-viewer-port", str(self.web_port), "--server-memory-limit", GRPC_MEMORY_LIMIT]
        announced = tempfile.TemporaryFile()     # the server's log: it names the ports it bound
        try:
            # its two "listening on" lines are info level (this process quiets rerun to warnings)
            env = {**os.environ, "RUST_LOG": "warn,re_grpc_server=info,re_sdk::web_viewer=info"}
            proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=announced, stderr=subprocess.STDOUT,
                                    env=env, preexec_fn=die_with_parent)
        except OSError as e:
            announced.close()
            raise ViewerError(f"cannot start the Rerun server ({e.strerror or e})") from None
        self._proc, self.pid = proc, proc.pid
        with announced:
            if 0 in (self.grpc_port, self.web_port):
                bound = _announced_ports(announced, proc, START_S)
                if bound is None:
                    self.stop()
                    raise ViewerError("the Rerun server started for port 0 did not say which ports it bound; "
                                      "give --web-port and --grpc-port")
                self.grpc_port, self.web_port = bound
        if not (_listening(self.grpc_port, self.host, proc, START_S)
                and _listening(self.web_port, self.host, proc, START_S)):
            self.stop()
            raise ViewerError(f"cannot serve the viewer on {self.bind} ports {self.web_port} (web) and "
                              f"{self.grpc_port} (gRPC): the server did not start")
        uri = f"rerun+http://{self.host}:{self.grpc_port}/proxy"
        rec.connect_grpc(uri, default_blueprint=blueprint)
        self.url = f"http://{self.host}:{self.web_port}/?url={urllib.parse.quote(uri, safe='')}"
        return rec

    def close(self, rec: Recording, recording_id: str, ok: bool, failure: BaseException | None = None) -> None:
        if failure is not None:
            self.stop()
        _live_failure(failure)
        _flush_live(rec)
        if not ok:
            self.stop()

    def stop(self) -> None:
        """End the server (and what it serves)."""
        proc = self._proc
        if proc is not None and proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


START_S = 30.0
"""How long the web sink's server may take to listen."""
_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_GRPC_LINE = re.compile(r"gRPC connections on \S+:(\d+)")
_WEB_LINE = re.compile(r"web-viewer at https?://[^\s/]+:(\d+)")


def _announced_ports(log: IO[bytes], proc: subprocess.Popen[bytes], wait_s: float) -> tuple[int, int] | None:
    """The (gRPC, web) ports the rerun server's log says it listens on, waiting up to
    `wait_s` while it runs; None when it does not say."""
    deadline = time.monotonic() + wait_s
    while True:
        log.seek(0)
        text = _ANSI.sub("", log.read().decode("utf-8", "replace"))
        grpc, web = _GRPC_LINE.search(text), _WEB_LINE.search(text)
        if grpc and web:
            return int(grpc.group(1)), int(web.group(1))
        if time.monotonic() >= deadline or proc.poll() is not None:
            return None
        time.sleep(0.05)
GRPC_MEMORY_LIMIT = "1GiB"
"""What the web sink's gRPC server buffers for viewers (rerun-sdk's default)."""
LIVE_FLUSH_S = 300.0
"""How long a live sink may take to accept the last of the data."""


def _free(port: int, bind: str = "0.0.0.0") -> bool:
    """Whether a server could listen on `port` at `bind`."""
    family = socket.AF_INET6 if ":" in bind else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as sock:
        try:
            sock.bind((bind, port))
        except OSError:
            return False
    return True


def _listening(port: int, host: str = "127.0.0.1", proc: subprocess.Popen[bytes] | None = None,
               wait_s: float = 1.0) -> bool:
    """Whether something listens on host:port, waiting up to `wait_s` (while `proc`, the
    server being started, is alive)."""
    deadline = time.monotonic() + wait_s
    while True:
        with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM) as sock:
            sock.settimeout(1.0)
            if sock.connect_ex((host, port)) == 0:
                return True
        if time.monotonic() >= deadline or (proc is not None and proc.poll() is not None):
            return False
        time.sleep(0.05)


def _flush_live(rec: Recording) -> None:
    try:
        rec.flush(timeout_sec=LIVE_FLUSH_S)
    except Exception as e:  # noqa: BLE001 - the SDK raises a bare RuntimeError-like on timeout
        raise ViewerError(f"the viewer did not take the data within {LIVE_FLUSH_S:.0f} s ({e})") from None
