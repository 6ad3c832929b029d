"""Input drift: a replay names what differs from the logged request and, unless
--strict, asks the model the logged prompt."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from owmm_logs import digest
from recorders.synthetic import SyntheticSpec, write_synthetic_episode
from replayers.replay import ReplayOptions, replay
from tests.chat_server import ChatServer, Reply
from tests.conftest import run_owmm
from tests.replay_support import lines, rewrite_log

OLD_INTRO = "An older template said this first. "


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_synthetic_episode(tmp_path_factory.mktemp("drift") / "src.mcap",
                                   SyntheticSpec(episode_id="drift-1", seed=5, steps=6, width=96, height=96))


def _refingerprint(rec: dict[str, Any]) -> dict[str, Any]:
    """Make a request record self-consistent again after an edit (as if logged so)."""
    texts = [p["text"] for p in rec["parts"] if p["type"] == "text"]
    rec["input_fingerprint"] = digest.input_fingerprint(rec["prompt_version"], texts,
                                                        [i["sha256"] for i in rec["images"]])
    rec["request_key"] = digest.request_key(rec["input_fingerprint"], rec["model"], rec["decoding"])
    return rec


def old_template(step: int, topic: str, rec: dict[str, Any]) -> dict[str, Any]:
    if topic.endswith("request"):
        rec["parts"][0]["text"] = OLD_INTRO + rec["parts"][0]["text"]
        _refingerprint(rec)
    return rec


def changed_image_3(step: int, topic: str, rec: dict[str, Any]) -> dict[str, Any]:
    if topic.endswith("request"):
        rec["images"][2]["sha256"] = "0" * 64      # the bytes logged for Image-3 are not these
        _refingerprint(rec)
    return rec


def other_summary_at_step_1(step: int, topic: str, rec: dict[str, Any]) -> dict[str, Any]:
    if topic.endswith("action") and step == 1:
        rec["summarization"] = "Something else happened."
    return rec


def _run(log: Path, out: Path, model: str = "oracle", strict: bool = False) -> list[dict[str, Any]]:
    replay([log], ReplayOptions(model=model, run_dir=out, strict=strict, progress=False,
                                model_options={"retries": 0} if model.startswith("openai") else {}))
    return lines(out / "steps.jsonl")


def test_a_changed_template_is_named_and_the_logged_prompt_is_sent(source: Path, tmp_path: Path) -> None:
    log = rewrite_log(source, tmp_path / "old.mcap", old_template)
    with ChatServer(default=Reply(text='{"action": "search_scene_frame", "action_information": 1}')) as srv:
        recs = _run(log, tmp_path / "run", model=f"openai:{srv.url}#owmm-vlm")
        assert srv.errors == []
        sent = [r.body["messages"][0]["content"][0]["text"] for r in srv.requests]
    assert len(sent) == 6 and all(t.startswith(OLD_INTRO) for t in sent)     # the logged text went out
    for r in recs:
        fp = r["fingerprint"]
        assert r["status"] == "ok"
        assert fp["drift"] == ["prompt template"] and fp["prompt"] == "logged"
        assert fp["sent"] == fp["logged"] != fp["rebuilt"]
    summary = (tmp_path / "run" / "summary.json").read_text()
    assert '"prompt template": 6' in summary
    assert "## Input drift" in (tmp_path / "run" / "report.md").read_text()


def test_a_changed_image_is_named(source: Path, tmp_path: Path) -> None:
    recs = _run(rewrite_log(source, tmp_path / "img.mcap", changed_image_3), tmp_path / "run")
    assert {tuple(r["fingerprint"]["drift"]) for r in recs} == {("image 3",)}
    assert all(r["status"] == "ok" and r["scores"]["decision"] for r in recs)   # continued
    # the log's own bytes are sent: not what the logged fingerprint claims
    assert all(r["fingerprint"]["sent"] != r["fingerprint"]["logged"] for r in recs)


def test_a_changed_history_is_named_on_the_step_it_reaches(source: Path, tmp_path: Path) -> None:
    recs = _run(rewrite_log(source, tmp_path / "hist.mcap", other_summary_at_step_1), tmp_path / "run")
    assert [r["fingerprint"]["drift"] for r in recs] == [[], [], ["history"], [], [], []]
    assert recs[2]["fingerprint"]["prompt"] == "logged"
    assert recs[2]["fingerprint"]["sent"] == recs[2]["fingerprint"]["logged"]


def test_strict_makes_drift_an_error(source: Path, tmp_path: Path) -> None:
    log = rewrite_log(source, tmp_path / "old.mcap", old_template)
    res = run_owmm("replay", str(log), "--model", "oracle", "-o", str(tmp_path / "run"), "--strict", "--no-progress")
    assert res.returncode == 1, res.stderr
    assert "Traceback" not in res.stderr
    assert "--strict: 6 step(s) with drifted input were not replayed" in res.stderr
    recs = lines(tmp_path / "run" / "steps.jsonl")
    assert all(r["status"] == "error" and r["error"].startswith("input drift (prompt template)") for r in recs)
    assert all(r["answer"] is None for r in recs)
    # an undrifted log passes --strict
    res = run_owmm("replay", str(source), "--model", "oracle", "-o", str(tmp_path / "ok"), "--strict", "--no-progress")
    assert res.returncode == 0, res.stderr
