"""`owmm serve`: a real server process on 127.0.0.1, a WebSocket client speaking the
Foxglove protocol, every channel of the logs received byte for byte; seeking; errors."""

from __future__ import annotations

import asyncio
import os
import re
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from owmm_logs import contract
from tests.conftest import REPO, run_owmm

pytest.importorskip("foxglove", reason="the foxglove extra (foxglove-sdk) is not installed")
websockets = pytest.importorskip("websockets")
from tests.foxglove_client import SUBPROTOCOLS, Client  # noqa: E402 - after the importorskip checks above


def _log_messages(path: Path, offset: int = 0) -> list[tuple[str, int, bytes]]:
    with open(path, "rb") as f:
        reader = make_reader(f)
        return [(ch.topic, m.log_time + offset, bytes(m.data))
                for _s, ch, m in reader.iter_messages(log_time_order=True)]


def _schemas(path: Path) -> dict[str, tuple[str, str, bytes]]:
    with open(path, "rb") as f:
        s = make_reader(f).get_summary()
    assert s is not None
    return {ch.topic: (s.schemas[ch.schema_id].name, ch.message_encoding, bytes(s.schemas[ch.schema_id].data))
            for ch in s.channels.values()}


@contextmanager
def serving(*args: str) -> Iterator[int]:
    proc = subprocess.Popen([sys.executable, "-m", "owmm_cli", "serve", *args, "--port", "0"], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        m = re.search(r"ws://127\.0\.0\.1:(\d+)", line)
        assert m, (line, proc.stderr.read() if proc.poll() is not None and proc.stderr is not None else "")
        yield int(m.group(1))
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            assert proc.wait(timeout=20) == 0
        finally:
            if proc.poll() is None:
                proc.kill()


def _connect(port: int) -> Any:
    # max_queue=None: a client that stops reading while the server still plays must still read
    # the server's close frame (with a bounded queue, closing waits out websockets' 10 s timeout).
    return websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS, max_size=None, max_queue=None)


async def _session(port: int, want: list[tuple[str, int, bytes]], topics: set[str],
                   seek: int | None = None) -> tuple[Client, list[tuple[str, int, bytes]]]:
    async with _connect(port) as ws:
        assert ws.subprotocol in SUBPROTOCOLS
        c = Client(ws)
        await c.pump(lambda g: {ch["topic"] for ch in g.channels.values()} >= topics, 20)
        await c.subscribe_all()
        await c.control(play=True, speed=50.0)
        await c.pump(lambda g: len(g.messages) >= len(want), 60)
        first = list(c.got.messages)
        if seek is not None:
            c.got.messages.clear()
            c.got.times.clear()
            await c.control(play=True, speed=50.0, seek_ns=seek)
            n_after = sum(1 for _t, t, _d in want if t >= seek)
            await c.pump(lambda g: sum(1 for _tp, t, _d in g.messages if t >= seek) >= n_after, 60)
        return c, first


def test_a_client_receives_every_channel_byte_for_byte_and_can_seek(synthetic_log: Path) -> None:
    want = _log_messages(synthetic_log)
    schemas = _schemas(synthetic_log)
    steps = [t for topic, t, _ in want if topic == contract.STEP]
    seek = steps[4] + 1                                # just after step 4's record: steps 5… remain
    with serving(str(synthetic_log)) as port:
        c, first = asyncio.run(_session(port, want, set(schemas), seek))
    info = c.got.server_info
    assert "playbackControl" in info["capabilities"] and "time" in info["capabilities"]
    advertised = {ch["topic"]: ch for ch in c.got.channels.values()}
    assert set(advertised) == set(schemas)
    for topic, ch in advertised.items():
        name, encoding, schema = schemas[topic]
        assert (ch["schemaName"], ch["encoding"], ch["schemaEncoding"]) == (name, encoding, "ros2msg")
        assert ch["schema"].encode() == schema
    # Every message, in log time, byte for byte, at its log time.
    assert sorted(first) == sorted(want)
    assert [t for _, t, _ in first] == sorted(t for _, t, _ in first)
    for topic in schemas:
        assert [(t, d) for tp, t, d in first if tp == topic] == [(t, d) for tp, t, d in want if tp == topic], topic

    # After the seek: the latched messages again (a client's panels were cleared), then the rest.
    after = c.got.messages
    latched_topics = {t for t, ch in advertised.items() if "durability: 1" in ch["metadata"]["offered_qos_profiles"]}
    assert {contract.ROBOT_DESCRIPTION, contract.TF_STATIC, contract.SCENE_IMAGES} <= latched_topics
    latched = [m for m in want if m[0] in latched_topics]
    assert all(m in after for m in latched)
    assert [m for m in after if m[1] >= seek] == [m for m in want if m[1] >= seek]
    assert not [m for m in after if m[1] < seek and m not in latched]
    # The server's clock follows the seek back: it ticks again from there, not only past where it was.
    # (the last tick before it, at most 50 ms before the end, may still arrive: it is after the midpoint)
    midpoint = (seek + want[-1][1]) // 2
    assert any(seek <= t < midpoint for t in c.got.times), c.got.times


def test_logs_play_one_after_another_with_the_second_shifted(synthetic_log: Path, tmp_path: Path) -> None:
    from recorders.synthetic import SyntheticSpec, write_synthetic_episode
    from replayers.serve import GAP_NS
    other = write_synthetic_episode(tmp_path / "b.mcap", SyntheticSpec(episode_id="synth-8", seed=8, steps=3,
                                                                        width=96, height=96))
    a, b = _log_messages(synthetic_log), _log_messages(other)
    offset = a[-1][1] + GAP_NS - b[0][1]
    want = a + [(tp, t + offset, d) for tp, t, d in b]
    with serving(str(synthetic_log), str(other)) as port:
        c, first = asyncio.run(_session(port, want, set(_schemas(synthetic_log)) | set(_schemas(other))))
    assert sorted(first) == sorted(want)


def test_serve_errors_are_one_line_exit_2(tmp_path: Path, synthetic_log: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap")
    for args, needle in (([str(bad)], "bad.mcap"), ([str(tmp_path / "none.mcap")], "none.mcap"),
                         ([str(synthetic_log), "--replay", str(tmp_path)], "not a replay run directory"),
                         ([str(synthetic_log), "--speed", "0"], "--speed")):
        proc = run_owmm("serve", *args, "--port", "0", timeout=60)
        assert proc.returncode == 2, (args, proc.stderr)
        assert needle in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
        assert "Traceback" not in proc.stderr


def test_serve_without_the_extra_says_how_to_install_it(synthetic_log: Path, tmp_path: Path) -> None:
    # A foxglove package that cannot be imported, first on the path: as if the extra were missing.
    fake = tmp_path / "site" / "foxglove"
    fake.mkdir(parents=True)
    (fake / "__init__.py").write_text("raise ImportError('no foxglove here')\n")
    proc = run_owmm("serve", str(synthetic_log), "--port", "0", timeout=60,
                    env={"PYTHONPATH": f"{fake.parent}{os.pathsep}{REPO}"})
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip() == ("owmm: error: `owmm serve` needs foxglove-sdk, an optional extra: "
                                   "pip install 'owmm-logs[foxglove]'")


def test_a_replay_runs_answers_are_served_beside_the_log(synthetic_log: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    p = run_owmm("replay", str(synthetic_log), "-m", "baseline:center", "-o", str(run), "--no-progress")
    assert p.returncode in (0, 1), p.stderr
    [layer] = sorted((run / "replay").glob("*.mcap"))
    log_msgs = _log_messages(synthetic_log)
    # The layer's answers (not its own step records: the log's are the episode's).
    layer_msgs = [m for m in _log_messages(layer) if m[0].startswith(contract.REPLAY_PREFIX)]
    assert {tp for tp, _, _ in layer_msgs} >= {contract.REPLAY_ACTION, contract.REPLAY_RESPONSE, contract.REPLAY_STEP}
    want = log_msgs + layer_msgs
    topics = set(_schemas(synthetic_log)) | {tp for tp, _, _ in layer_msgs}
    with serving(str(synthetic_log), "--replay", str(run)) as port:
        c, first = asyncio.run(_session(port, want, topics))
    assert sorted(first) == sorted(want)
    assert [t for _, t, _ in first] == sorted(t for _, t, _ in first)      # the layer merged in by time
    assert {ch["topic"] for ch in c.got.channels.values()} == topics


def test_a_client_that_joins_late_gets_the_latched_messages_again(synthetic_log: Path) -> None:
    want = _log_messages(synthetic_log)
    topics = set(_schemas(synthetic_log))
    steps = [t for topic, t, _ in want if topic == contract.STEP]
    latched_in_contract = {t for t, spec in contract.TOPICS.items() if spec.latched}
    before = [m for m in want if m[0] in latched_in_contract and m[1] < steps[1]]

    async def late(port: int) -> tuple[Client, Client]:
        async with _connect(port) as ws_a:
            a = Client(ws_a)
            await a.pump(lambda g: {ch["topic"] for ch in g.channels.values()} >= topics, 20)
            await a.subscribe_all()
            await a.control(play=True, speed=20.0)
            # The preamble and two steps are out before the second client exists.
            await a.pump(lambda g: sum(1 for tp, _t, _d in g.messages if tp == contract.STEP) >= 2, 60)
            async with _connect(port) as ws_b:
                b = Client(ws_b)
                await b.pump(lambda g: {ch["topic"] for ch in g.channels.values()} >= topics, 20)
                await b.subscribe_all()
                # Every latched message logged before it joined (TimeoutError: they never came).
                await b.pump(lambda g: all(m in g.messages for m in before), 30)
                return a, b

    with serving(str(synthetic_log)) as port:
        a, b = asyncio.run(late(port))
    advertised = {ch["topic"] for ch in b.got.channels.values()
                  if "durability: 1" in ch["metadata"]["offered_qos_profiles"]}
    assert advertised == latched_in_contract & topics
    assert {contract.ROBOT_DESCRIPTION, contract.EPISODE_TOPIC, contract.SCENE_IMAGES} <= {m[0] for m in before}
    assert all(m in a.got.messages for m in before)
    assert all(m in b.got.messages for m in before)         # byte for byte, though sent before it joined
