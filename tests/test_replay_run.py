"""`owmm replay` end to end: oracle scores, outputs, determinism, workers, the replay layer."""

from __future__ import annotations

import json
import socket
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar
from xml.etree import ElementTree as ET

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from owmm_logs import contract
from owmm_logs.reader import EpisodeReader
from replayers.replay import ReplayOptions, replay
from tests.conftest import run_owmm
from tests.replay_support import lines

_T = TypeVar("_T")


def _present(value: _T | None) -> _T:
    """`value`, which the log must hold (a failed assertion when it does not)."""
    assert value is not None
    return value


@pytest.fixture(scope="module")
def logs(synthetic_logs: Callable[..., Path]) -> Path:
    """The shared synthetic episodes in the shape this module's scripts expect."""
    return synthetic_logs(n=3, steps=8)


@pytest.fixture(scope="module")
def oracle_run(logs: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("runs") / "oracle"
    result = replay([logs], ReplayOptions(model="oracle", run_dir=run, progress=False))
    assert result.exit_code == 0 and result.problems == []
    return run


def test_oracle_scores_full_marks_on_logs_with_ground_truth(oracle_run: Path) -> None:
    s = json.loads((oracle_run / "summary.json").read_text())
    m = s["metrics"]
    assert m["decision_making"] == {"correct": 24, "count": 24, "rate": 1.0, "ci95": [1.0, 1.0]}
    assert m["image_retrieval"]["rate"] == 1.0 and m["image_retrieval"]["count"] == 6
    for kind in ("object", "receptacle", "navigation"):
        assert m["grounding"][kind]["count"] > 0 and m["grounding"][kind]["mean"] >= 0.99
    assert s["counts"] == {"steps": 24, "ok": 24, "errors": 0, "scored": 24, "drifted": 0,
                           "logs": 3, "episodes": 3, "skipped_logs": 0}
    assert sorted(s["by_split"]) == ["test", "val"]
    assert s["by_split"]["val"]["counts"]["steps"] == 8
    assert len(s["by_scene"]) == 3 and all(v["counts"]["steps"] == 8 for v in s["by_scene"].values())
    assert s["agreement_with_log"]["same_action_rate"] == 1.0
    assert s["model"] == "oracle" and s["episode_ids"] == ["ep-0", "ep-1", "ep-2"]


def test_step_records_carry_ids_fingerprints_answers_scores_and_diffs(oracle_run: Path, logs: Path) -> None:
    recs = lines(oracle_run / "steps.jsonl")
    assert [(r["episode_id"], r["step"]) for r in recs] == [(f"ep-{e}", k) for e in range(3) for k in range(8)]
    with EpisodeReader(logs / "ep1.mcap") as r:
        logged = list(r)
    for rec, step in zip(recs[8:16], logged, strict=True):
        assert rec["status"] == "ok" and rec["error"] is None
        assert (rec["start_ns"], rec["end_ns"]) == (step.start_ns, step.end_ns)
        fp = rec["fingerprint"]
        assert fp["logged"] == fp["rebuilt"] == fp["sent"] == _present(step.request)["input_fingerprint"]
        assert fp["drift"] == [] and fp["prompt"] == "rebuilt"
        assert rec["request_key"] == _present(step.request)["request_key"]       # same model, same question
        assert rec["answer"]["model"] == "oracle" and rec["answer"]["text"].startswith("{")
        assert rec["action"]["kind"] == _present(step.action)["kind"] == rec["ground_truth"]["action"]
        assert rec["diff"]["action_changed"] is False and rec["diff"]["frame_changed"] is False
        if rec["action"]["box"] is not None:
            assert rec["diff"]["box_center_moved"] == 0.0
            assert rec["diff"]["target_moved_m"] == pytest.approx(0.0, abs=1e-5)
            assert rec["action"]["target"]["valid"] is True
            assert rec["scores"]["target_error_m"] == pytest.approx(0.0, abs=1e-5)
    assert all("latency" not in json.dumps(r) for r in recs)
    timings = lines(oracle_run / "timings.jsonl")
    assert [(t["episode_id"], t["step"]) for t in timings] == [(r["episode_id"], r["step"]) for r in recs]
    assert all(t["step_s"] > 0 for t in timings)


def test_report_and_junit(oracle_run: Path) -> None:
    md = (oracle_run / "report.md").read_text()
    assert "| Model | Ego-centric decision-making | Image retrieval | Affordance grounding: object | " \
           "receptacle | navigation |" in md
    assert "| oracle | 100.0% | 100.0% | 1.000 ± 0.000 | 1.000 ± 0.000 | 1.000 ± 0.000 |" in md
    assert "Default tolerances: decision_making 0.01" in md
    root = ET.parse(oracle_run / "junit.xml").getroot()
    suite = root.find("testsuite")
    assert suite is not None and suite.get("tests") == "3" and suite.get("errors") == "0"
    assert [c.get("name") for c in suite.iter("testcase")] == ["ep-0", "ep-1", "ep-2"]
    assert "timestamp" not in (oracle_run / "junit.xml").read_text()


def test_replay_layer_is_a_ros2_mcap_aligned_with_the_source(oracle_run: Path, logs: Path) -> None:
    layer = oracle_run / "replay" / "ep-1.mcap"
    with open(layer, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None
        topics = {c.topic for c in summary.channels.values()}
        assert set(contract.REPLAY_TOPICS) <= topics
        assert all("offered_qos_profiles" in c.metadata for c in summary.channels.values())
        decoded = [(ch.topic, msg) for _s, ch, _m, msg in reader.iter_decoded_messages()]
    steps = [json.loads(m.data) for t, m in decoded if t == contract.REPLAY_STEP]
    recs = [r for r in lines(oracle_run / "steps.jsonl") if r["episode_id"] == "ep-1"]
    assert [s["index"] for s in steps] == list(range(8))
    assert all(s["schema"] == contract.REPLAY_STEP_SCHEMA and s["status"] == "ok" for s in steps)
    actions = [json.loads(m.data) for t, m in decoded if t == contract.REPLAY_ACTION]
    assert [a["kind"] for a in actions] == [r["action"]["kind"] for r in recs]
    assert all(a["model"] == "oracle" for a in actions)

    with EpisodeReader(layer) as rl, EpisodeReader(logs / "ep1.mcap") as src:
        assert rl.episode.source == "replay" and rl.episode.episode_id == "ep-1"
        assert rl.episode.extra["source_episode"] == "ep-1"
        assert rl.episode.extra["source_log"] == "ep1.mcap"      # by name: results never hold the typed path
        assert rl.episode.extra["model"] == "oracle"
        assert [(s.index, s.start_ns, s.end_ns) for s in rl] == [(s.index, s.start_ns, s.end_ns) for s in src]
        assert rl.step(3).topic_messages(contract.REPLAY_ACTION)
        assert rl.result is not None and rl.result["outcome"] == "replayed"


def test_runs_are_byte_identical_whatever_the_number_of_workers(logs: Path, oracle_run: Path, tmp_path: Path) -> None:
    outs = []
    for name, extra in (("again", []), ("two", ["--workers", "2"])):
        res = run_owmm("replay", str(logs), "--model", "oracle", "-o", str(tmp_path / name), "--no-progress", *extra)
        assert res.returncode == 0, res.stderr
        outs.append(tmp_path / name)
    for run in outs:
        for name in ("steps.jsonl", "summary.json", "report.md", "junit.xml"):
            assert (run / name).read_bytes() == (oracle_run / name).read_bytes(), (run, name)
        for layer in sorted((oracle_run / "replay").iterdir()):
            assert (run / "replay" / layer.name).read_bytes() == layer.read_bytes()
    host = socket.gethostname()
    text = (oracle_run / "steps.jsonl").read_text() + (oracle_run / "summary.json").read_text()
    assert host not in text and str(oracle_run) not in text


def test_cli_prints_the_summary_as_a_table_or_json(logs: Path, tmp_path: Path) -> None:
    res = run_owmm("replay", str(logs / "ep0.mcap"), "--model", "oracle", "-o", str(tmp_path / "a"))
    assert res.returncode == 0, res.stderr
    assert "decision" in res.stdout and "100.0%" in res.stdout and "overall" in res.stdout
    assert "8/8" in res.stderr                       # the progress bar goes to stderr
    res = run_owmm("replay", str(logs / "ep0.mcap"), "--model", "oracle", "-o", str(tmp_path / "b"),
                   "--json", "--no-progress")
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["counts"]["steps"] == 8
    assert res.stderr == ""


def test_results_do_not_depend_on_how_the_log_path_was_typed(logs: Path, tmp_path: Path) -> None:
    import os
    a, b = tmp_path / "a", tmp_path / "b"
    replay([logs / "ep0.mcap"], ReplayOptions(model="oracle", run_dir=a, progress=False))
    rel = os.path.relpath(logs / "ep0.mcap", Path.cwd())
    replay([rel], ReplayOptions(model="oracle", run_dir=b, progress=False))
    assert (a / "steps.jsonl").read_bytes() == (b / "steps.jsonl").read_bytes()
    assert (a / "summary.json").read_bytes() == (b / "summary.json").read_bytes()
