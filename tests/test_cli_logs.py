"""`owmm info`, `owmm demo`, `--help`, and the committed sample logs."""

from __future__ import annotations

import json
from pathlib import Path

from owmm_logs import contract
from owmm_logs.check import check_log
from tests.conftest import REPO, run_owmm


def test_info_table_and_json(synthetic_log: Path) -> None:
    p = run_owmm("info", str(synthetic_log))
    assert p.returncode == 0, p.stderr
    assert "synth-7" in p.stdout and "8 · 8 scene frames" in p.stdout
    assert contract.RGB in p.stdout and "sensor_msgs/msg/CompressedImage" in p.stdout
    d = json.loads(run_owmm("info", str(synthetic_log), "--json").stdout)
    assert d["steps"] == 8 and d["scene_frames"] == 8 and d["episode_id"] == "synth-7"
    counts = {c["topic"]: c["count"] for c in d["channels"]}
    assert counts[contract.STEP] == 8 and counts[contract.SCENE_IMAGES] == 8
    assert d["duration_s"] > 0 and d["size_bytes"] == synthetic_log.stat().st_size
    assert d["result"]["outcome"] == "success"


def test_help_everywhere() -> None:
    top = run_owmm("--help")
    assert top.returncode == 0
    for cmd in ("info", "check", "recover", "demo"):
        assert cmd in top.stdout
        p = run_owmm(cmd, "--help")
        assert p.returncode == 0 and "Usage" in p.stdout, cmd


def test_usage_error_exits_2() -> None:
    p = run_owmm("info")
    assert p.returncode == 2 and "Traceback" not in p.stderr


def test_demo_writes_a_checked_episode(tmp_path: Path) -> None:
    p = run_owmm("demo", "-o", str(tmp_path), "--synthetic", "--steps", "3")
    assert p.returncode == 0, p.stderr
    log = tmp_path / "demo_episode.mcap"
    assert check_log(log) == []
    assert "steps" in p.stdout and "3 · 8 scene frames" in p.stdout


def test_sample_logs_pass_check_and_stay_small() -> None:
    logs = sorted((REPO / "sample_logs").glob("*.mcap"))
    assert logs, "sample_logs/ holds at least one episode"
    assert sum(p.stat().st_size for p in logs) <= 2 * 1024 * 1024
    for log in logs:
        assert check_log(log) == [], log
