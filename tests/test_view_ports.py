"""Reading back the port a server bound for port 0."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys

import pytest

from replayers.view.ports import listening_ports, process_tree_port

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="ports are read from /proc")


def test_a_listening_socket_is_seen_and_then_gone() -> None:
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    port = server.getsockname()[1]
    try:
        assert port in listening_ports()
    finally:
        server.close()
    assert port not in listening_ports()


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
