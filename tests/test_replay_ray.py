"""`owmm replay --ray`: the same work on a (local) Ray cluster gives the same bytes."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from tests.conftest import run_owmm
from tests.replay_support import make_logs

# Looked up, not imported: the tests start Ray in their own processes or import it when run.
pytestmark = pytest.mark.skipif(importlib.util.find_spec("ray") is None,
                                reason="ray is an optional extra (pip install 'owmm-logs[ray]')")


def test_ray_results_are_identical_to_a_local_run(tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    make_logs(logs, n=3, steps=4)
    res = run_owmm("replay", str(logs), "--model", "oracle", "-o", str(tmp_path / "local"), "--no-progress")
    assert res.returncode == 0, res.stderr
    res = run_owmm("replay", str(logs), "--model", "oracle", "-o", str(tmp_path / "ray"), "--ray", "local",
                   "--workers", "2", "--no-progress", timeout=240)
    assert res.returncode == 0, res.stderr
    for name in ("steps.jsonl", "summary.json", "report.md", "junit.xml"):
        assert (tmp_path / "ray" / name).read_bytes() == (tmp_path / "local" / name).read_bytes(), name
    for layer in sorted((tmp_path / "local" / "replay").iterdir()):
        assert (tmp_path / "ray" / "replay" / layer.name).read_bytes() == layer.read_bytes()


def test_ray_tasks_of_a_served_model_reserve_no_cpu(tmp_path: Path) -> None:
    import os

    from owmm_logs.agent.parse import format_answer
    from tests.chat_server import ChatServer, Reply

    cpus = os.cpu_count() or 1
    wide = cpus + 2                       # more tasks at once than the local cluster has cores
    logs = tmp_path / "logs"
    make_logs(logs, n=wide, steps=3, size=48)
    answer = format_answer("search_scene_frame", frame=1)
    # each request is held until more than the core count are in flight at once (30 s at most)
    with ChatServer(default=Reply(answer), gate=cpus + 1) as srv:
        res = run_owmm("replay", str(logs), "--model", f"openai:{srv.url}#owmm-vlm", "-o", str(tmp_path / "ray"),
                       "--ray", "local", "--workers", str(wide), "--max-inflight", str(wide),
                       "--model-option", "layout=interleaved", "--no-progress", timeout=300)
        assert res.returncode == 0, res.stderr
        assert srv.chat_count == 3 * wide and srv.errors == []
        # a task reserving a CPU would cap this at the core count
        assert cpus < srv.max_in_flight <= wide


def test_a_tripped_breaker_stays_with_its_run_on_a_cluster_that_serves_several(tmp_path: Path) -> None:
    import logging

    import ray

    from owmm_logs.agent.parse import format_answer
    from replayers.replay import ReplayOptions, replay
    from tests.chat_server import ChatServer, Reply, free_port

    logs = tmp_path / "logs"
    make_logs(logs, n=1, steps=3, size=48)
    port = free_port()
    spec = f"openai:http://127.0.0.1:{port}/v1#owmm-vlm"
    options = {"layout": "interleaved", "retries": 0}

    def run(name: str) -> dict:
        return replay([logs], ReplayOptions(model=spec, run_dir=tmp_path / name, progress=False, workers=1,
                                            ray_address="local", model_options=options,
                                            max_consecutive_errors=2)).summary

    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False, logging_level=logging.ERROR)
    try:
        with ChatServer(default=Reply(status=400, text="down"), port=port):
            assert run("down")["stopped"]                       # its worker's breaker tripped …
        with ChatServer(default=Reply(format_answer("search_scene_frame", frame=1)), port=port) as srv:
            up = run("up")                                      # … the same worker process, another run
            assert srv.chat_count == 3
    finally:
        ray.shutdown()
    assert up["stopped"] is None and up["counts"]["errors"] == 0
