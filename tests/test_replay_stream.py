"""`owmm replay` results stream: summary.json built online equals the summary of the
written steps.jsonl, errors past the listed ones are still counted, and memory is flat in
the number of steps."""

from __future__ import annotations

import json
from pathlib import Path

from replayers.replay import ReplayOptions, replay
from replayers.replay.failures import AnswerFacts
from replayers.replay.sink import iter_steps
from replayers.replay.summary import MAX_LISTED_ERRORS, SummaryBuilder, summarize
from tests.replay_support import make_logs


def test_online_summary_is_the_summary_of_the_written_steps(tmp_path: Path) -> None:
    logs = make_logs(tmp_path / "logs", n=3, steps=6)
    res = replay(logs, ReplayOptions(model="baseline:random?seed=3", run_dir=tmp_path / "run", progress=False))
    records = list(iter_steps(tmp_path / "run" / "steps.jsonl"))
    assert len(records) == res.summary["counts"]["steps"] == 18
    again = summarize(records, model_id=res.summary["model"], decoding=res.summary["decoding"],
                      logs=res.summary["counts"]["logs"], episodes=res.summary["episode_ids"],
                      skipped=res.summary["skipped"])
    facts = AnswerFacts()                  # the answers' facts, gathered from the same records
    for r in records:
        facts.add(r)
    again.update(facts.to_json(res.outcomes))
    assert json.loads((tmp_path / "run" / "summary.json").read_text()) == json.loads(json.dumps(again))
    assert [(r["episode_id"], r["step"]) for r in records] == sorted((r["episode_id"], r["step"]) for r in records)


def test_errors_past_the_listed_ones_are_counted_per_episode() -> None:
    b = SummaryBuilder()
    for i in range(MAX_LISTED_ERRORS + 50):
        b.add({"episode_id": f"e{i % 2}", "step": i, "status": "error", "error": f"boom {i}", "split": "test"})
    b.add({"episode_id": "e0", "step": 999, "status": "ok", "split": "test",
           "diff": {"action_changed": False, "box_center_moved": 3.0}})
    s = b.result(model_id="m", decoding={}, logs=1, episodes=["e0", "e1"], skipped=[])
    assert s["errors_listed"] == len(s["errors"]) == MAX_LISTED_ERRORS
    assert s["errors_by_episode"] == {"e0": 125, "e1": 125} and s["counts"]["errors"] == 250
    assert b.first_error == "boom 0"
    assert s["agreement_with_log"]["box_center_moved_mean"] == 3.0 and s["agreement_with_log"]["same_action"] == 1


def test_memory_is_flat_in_the_number_of_steps(tmp_path: Path) -> None:
    """18× the steps (more and longer episodes) cost about the same peak: no step record
    is held past its episode's part (the old run held them all until the end)."""
    import tracemalloc

    def peak(n: int, steps: int) -> int:
        logs = make_logs(tmp_path / f"logs{n}x{steps}", n=n, steps=steps, size=64)
        tracemalloc.start()
        try:
            replay(logs, ReplayOptions(model="oracle", run_dir=tmp_path / f"run{n}x{steps}", progress=False))
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    short, long = peak(2, 10), peak(12, 30)
    assert long < 1.5 * short + 300_000, (short, long)
