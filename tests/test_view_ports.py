"""Reading back the port a server bound for port 0."""

from __future__ import annotations

import socket
import sys

import pytest

from replayers.view.ports import bound_port, listening_ports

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


def test_the_uri_gets_the_bound_port() -> None:
    from replayers.view.sinks import uri_with_port
    assert uri_with_port("rerun+http://127.0.0.1:0/proxy", 43210) == "rerun+http://127.0.0.1:43210/proxy"
