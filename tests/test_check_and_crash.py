"""`owmm check` finds contract violations; a killed writer loses at most the step in progress."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import Writer

from owmm_logs import contract, rosmsg
from owmm_logs.check import check_log
from owmm_logs.episode import EpisodeInfo
from owmm_logs.geometry import Intrinsics
from owmm_logs.reader import EpisodeReader
from owmm_logs.writer import EpisodeWriter
from tests.conftest import REPO, run_owmm

INFO = EpisodeInfo(episode_id="bad", task="Move x from the a to the b.", scene="s", source="sim")


def test_synthetic_log_passes(synthetic_log: Path) -> None:
    assert check_log(synthetic_log) == []
    p = run_owmm("check", str(synthetic_log))
    assert p.returncode == 0 and p.stdout.strip().endswith(": ok")


def test_violations_are_listed(tmp_path: Path) -> None:
    path = tmp_path / "v.mcap"
    png = b"\x89PNG fake bytes"
    with EpisodeWriter(path, INFO) as w:
        w.add_scene_frame(1, png, "png", np.eye(4), 5)
        with w.begin_step(10) as s:   # complete but for the request's digests
            s.camera(10, png, "png", np.zeros((2, 2), np.float32), Intrinsics.from_fov(2, 2, 90))
            s.request(10, {"schema": contract.REQUEST_SCHEMA, "images": [
                {"topic": contract.RGB, "stamp_ns": 10, "sha256": "0" * 64}]})
            s.response(10, "{}")
            s.action(10, {"schema": "owmm.action/999"})
            s.end(20)
        with w.begin_step(30) as s:   # no depth, no agent messages
            s.response(30, "hello")
            s.end(40)
        w.set_result("success")
    codes = [v.code for v in check_log(path)]
    messages = "\n".join(str(v) for v in check_log(path))
    assert "request record lacks a sha256 'input_fingerprint'" in messages
    assert "request image 1 digest differs from the logged bytes" in messages
    assert "schema is not 'owmm.action/1'" in messages
    assert f"step 1: no {contract.DEPTH} message" in messages
    assert f"required topic {contract.JOINT_STATES} is missing" in messages
    assert {"digest", "json", "step", "topic"} <= set(codes)
    p = run_owmm("check", str(path))
    assert p.returncode == 1
    assert "violation(s)" in p.stdout and "[digest]" in p.stdout


def test_channel_level_violations(tmp_path: Path) -> None:
    """A hand-made ros2 MCAP with a wrong type, a partial schema and no QoS metadata."""
    path = tmp_path / "c.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        w.add_metadata(contract.EPISODE_METADATA, INFO.to_metadata())
        sid = w.register_schema("sensor_msgs/msg/Image", "ros2msg", b"std_msgs/Header header\nuint32 height\n")
        cid = w.register_channel(contract.RGB, "cdr", sid)   # wrong type, no QoS
        w.add_message(cid, 1, b"\x00\x01\x00\x00", 1)
        sid2 = w.register_schema("std_msgs/msg/String", "ros2msg", rosmsg.message_definition("std_msgs/msg/String").encode())
        cid2 = w.register_channel(contract.STEP, "json", sid2, {"offered_qos_profiles": ""})
        w.add_message(cid2, 2, bytes(rosmsg.serialize(rosmsg.string("{}"), "std_msgs/msg/String")), 2)
        w.finish()
    text = "\n".join(str(v) for v in check_log(path))
    assert f"{contract.RGB}: type sensor_msgs/msg/Image, the contract says sensor_msgs/msg/CompressedImage" in text
    assert f"{contract.RGB}: no offered_qos_profiles" in text
    assert "is not a complete ros2msg definition" in text
    assert f"{contract.STEP}: message encoding 'json'" in text
    assert "does not decode" in text


WRITER_SCRIPT = textwrap.dedent('''
    import sys, time
    import numpy as np
    from owmm_logs.writer import EpisodeWriter
    from owmm_logs.episode import EpisodeInfo
    from owmm_logs.geometry import Intrinsics
    info = EpisodeInfo(episode_id="killed", task="Move x from the a to the b.", scene="s", source="sim")
    w = EpisodeWriter(sys.argv[1], info)
    w.add_scene_frame(1, b"scene", "png", np.eye(4), 1)
    k = Intrinsics.from_fov(8, 8, 90)
    for i in range(1000):
        s = w.begin_step(10 + i * 100)
        s.camera(10 + i * 100, b"img%d" % i, "png", np.ones((8, 8), np.float32), k)
        s.response(10 + i * 100, "answer %d" % i)
        s.end(60 + i * 100)
        print("done", i, flush=True)
        s = w.begin_step(70 + i * 100)      # a step in progress when the kill lands
        s.response(70 + i * 100, "half")
        time.sleep(0.01)
        s.abort()
''')


@pytest.mark.faults
def test_killed_writer_loses_at_most_the_step_in_progress(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen([sys.executable, "-c", WRITER_SCRIPT, str(path)], stdout=subprocess.PIPE,
                            text=True, cwd=REPO)
    assert proc.stdout is not None
    done = 0
    for _line in proc.stdout:
        done += 1
        if done == 5:
            os.kill(proc.pid, signal.SIGKILL)
            break
    done += sum(1 for _ in proc.stdout)   # lines printed before the kill landed
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    fixed = tmp_path / "fixed.mcap"
    p = run_owmm("recover", str(path), "-o", str(fixed), "--json")
    assert p.returncode == 0, p.stderr
    report = json.loads(p.stdout)
    # Every step reported done is on disk; at most one more finished but did not print.
    assert done <= report["steps_kept"] <= done + 1
    with EpisodeReader(fixed) as r:
        assert [s.response for s in r] == [f"answer {i}" for i in range(report["steps_kept"])]
        assert r.result is not None
        assert r.result["outcome"] == "truncated"
