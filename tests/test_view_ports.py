"""Reading back the port a server bound for port 0."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys

import pytest

from replayers.view.ports import bound_port, listening_ports, process_tree_port

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="ports are read from /proc")


def test_the_port_a_server_binds_for_port_0_is_read_back() -> None:
    servers: list[socket.socket] = []

    def start() -> None:
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        s.listen()
        servers.append(s)

    try:
        port = bound_port(start)
        assert port == servers[0].getsockname()[1]
        assert port in listening_ports()
    finally:
        for s in servers:
            s.close()
    assert port not in listening_ports()


def test_a_start_that_binds_nothing_gives_no_port() -> None:
    assert bound_port(lambda: None, timeout_s=0.1) is None


def test_the_port_a_grandchild_process_binds_is_read_back() -> None:
    """As a spawned viewer runs its native binary: a child process that starts the server."""
    server = ("import socket, sys, time\n"
              "s = socket.socket(); s.bind(('127.0.0.1', 0)); s.listen()\n"
              "print(s.getsockname()[1], flush=True); time.sleep(60)\n")
    wrapper = f"import subprocess, sys; subprocess.run([sys.executable, '-c', {server!r}])"
    proc = subprocess.Popen([sys.executable, "-c", wrapper], stdout=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        assert proc.stdout is not None
        expected = int(proc.stdout.readline())
        assert process_tree_port(proc.pid) == expected
    finally:
        os.killpg(proc.pid, signal.SIGKILL)      # the wrapper and the server it started
        proc.wait(timeout=10)


def test_the_uri_gets_the_bound_port() -> None:
    from replayers.view.sinks import uri_with_port
    assert uri_with_port("rerun+http://127.0.0.1:0/proxy", 43210) == "rerun+http://127.0.0.1:43210/proxy"
