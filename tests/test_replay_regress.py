"""Regression against a baseline run: metrics with tolerances, and step by step."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest

from owmm_logs.agent.parse import format_answer
from replayers.replay import (
    ReplayOptions,
    compare_runs,
    load_baseline,
    parse_tolerances,
    replay,
)
from replayers.replay.regress import DEFAULT_TOLERANCES, ToleranceError
from tests.conftest import run_owmm
from tests.replay_support import lines, make_logs, rewrite_log, set_cassette_answer


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Logs, a cassette of the oracle's answers to them, and a baseline run replaying it."""
    root = tmp_path_factory.mktemp("regress")
    make_logs(root / "logs", n=2, steps=8)
    cas = root / "cassette"
    replay([root / "logs"], ReplayOptions(model=f"cassette:{cas}?mode=record-new&model=oracle",
                                          run_dir=root / "recording", progress=False))
    replay([root / "logs"], ReplayOptions(model=f"cassette:{cas}", run_dir=root / "base", progress=False))
    return {"root": root, "logs": root / "logs", "cassette": cas, "base": root / "base"}


def worse_cassette(setup: dict[str, Path], dest: Path) -> Path:
    """The baseline's answers with two made worse: a wrong frame and a far-off pick box."""
    shutil.copytree(setup["cassette"], dest)
    set_cassette_answer(dest, "ep-0:0", format_answer("search_scene_frame", frame=8 if _gt_frame(setup) != 8 else 1))
    set_cassette_answer(dest, "ep-1:3", format_answer("pick", box=(0, 0, 40, 40)))
    return dest


def _gt_frame(setup: dict[str, Path]) -> int:
    return int(lines(setup["base"] / "steps.jsonl")[0]["ground_truth"]["frame"])


def _run(setup: dict[str, Path], spec: str, out: Path, *extra: str, logs: Path | None = None) -> Any:
    return run_owmm("replay", str(logs or setup["logs"]), "--model", spec, "-o", str(out),
                    "--baseline", str(setup["base"]), "--no-progress", *extra)


def test_the_same_answers_are_never_a_regression(setup: dict[str, Path], tmp_path: Path) -> None:
    res = _run(setup, f"cassette:{setup['cassette']}", tmp_path / "again")
    assert res.returncode == 0, res.stderr
    assert "no regression (0 step(s) changed, 0 regressed)" in res.stdout
    reg = json.loads((tmp_path / "again" / "regression.json").read_text())
    assert reg["regression"] is False and reg["steps"]["compared"] == 16 and reg["steps"]["changed"] == 0
    assert {m["status"] for m in reg["metrics"]} == {"ok"}
    # a run compared with itself
    base = load_baseline(setup["base"])
    summary = json.loads((setup["base"] / "summary.json").read_text())
    self_cmp = compare_runs(summary, lines(setup["base"] / "steps.jsonl"), base)
    assert self_cmp["regression"] is False and self_cmp["steps"]["changed"] == 0
    assert all(m["delta"] in (0, 0.0) for m in self_cmp["metrics"])


def test_worse_answers_regress_metric_by_metric_and_step_by_step(setup: dict[str, Path], tmp_path: Path) -> None:
    cas = worse_cassette(setup, tmp_path / "cas")
    res = _run(setup, f"cassette:{cas}", tmp_path / "worse")
    assert res.returncode == 1, res.stderr
    assert "REGRESSION" in res.stdout
    assert "owmm: regression against" in res.stderr and "image_retrieval" in res.stderr
    assert "Traceback" not in res.stderr
    reg = json.loads((tmp_path / "worse" / "regression.json").read_text())
    status = {m["metric"]: m["status"] for m in reg["metrics"]}
    assert status["image_retrieval"] == "regressed" and status["grounding.object"] == "regressed"
    assert status["decision_making"] == "ok"       # the actions stayed right
    assert status["errors"] == "ok"
    listed = {(e["episode_id"], e["step"]): e for e in reg["steps"]["listed"]}
    assert set(listed) == {("ep-0", 0), ("ep-1", 3)}
    assert listed[("ep-0", 0)]["changes"] == ["frame"] and listed[("ep-0", 0)]["why"] == ["retrieval right → wrong"]
    assert listed[("ep-1", 3)]["changes"] == ["box"] and listed[("ep-1", 3)]["why"][0].startswith("grounding 1.000 → ")
    assert reg["steps"]["regressed"] == 2
    junit = (tmp_path / "worse" / "junit.xml").read_text()
    assert 'name="owmm.replay.regression"' in junit and "2 of 16 step(s) regressed" in junit
    md = (tmp_path / "worse" / "report.md").read_text()
    assert "**REGRESSION**" in md and "| baseline: oracle |" in md

    # loose metric tolerances: the steps still regress
    res = _run(setup, f"cassette:{cas}", tmp_path / "loose", "--tolerance", "image_retrieval=1",
               "--tolerance", "grounding.object=1")
    assert res.returncode == 1
    reg = json.loads((tmp_path / "loose" / "regression.json").read_text())
    assert {m["status"] for m in reg["metrics"]} == {"ok"} and reg["steps"]["regressed"] == 2
    assert reg["tolerances"]["image_retrieval"] == 1.0
    # a box threshold larger than the move: only the frame flip is left
    res = _run(setup, f"cassette:{cas}", tmp_path / "box", "--tolerance", "box=2000",
               "--tolerance", "image_retrieval=1", "--tolerance", "grounding.object=1")
    reg = json.loads((tmp_path / "box" / "regression.json").read_text())
    assert [(e["episode_id"], e["step"]) for e in reg["steps"]["listed"]] == [("ep-0", 0)]


def test_improvements_are_changes_not_regressions(setup: dict[str, Path], tmp_path: Path) -> None:
    cas = worse_cassette(setup, tmp_path / "cas")
    replay([setup["logs"]], ReplayOptions(model=f"cassette:{cas}", run_dir=tmp_path / "worse", progress=False))
    better = compare_runs(json.loads((setup["base"] / "summary.json").read_text()),
                          lines(setup["base"] / "steps.jsonl"), load_baseline(tmp_path / "worse"))
    assert better["regression"] is False
    assert better["steps"]["changed"] == 2 and better["steps"]["regressed"] == 0
    assert {m["metric"]: m["status"] for m in better["metrics"]}["image_retrieval"] == "improved"


def test_without_ground_truth_any_change_is_flagged(setup: dict[str, Path], tmp_path: Path) -> None:
    def no_gt(step: int, topic: str, rec: dict[str, Any]) -> dict[str, Any]:
        if topic.endswith("/step"):
            rec["ground_truth"] = None
        return rec
    logs = tmp_path / "nogt"
    for p in sorted(setup["logs"].glob("*.mcap")):
        rewrite_log(p, logs / p.name, no_gt)
    base = tmp_path / "base"
    replay([logs], ReplayOptions(model=f"cassette:{setup['cassette']}", run_dir=base, progress=False))
    summary = json.loads((base / "summary.json").read_text())
    assert summary["counts"]["scored"] == 0 and summary["metrics"]["decision_making"]["rate"] is None
    assert summary["agreement_with_log"]["same_action_rate"] == 1.0
    cas = worse_cassette(setup, tmp_path / "cas")
    res = run_owmm("replay", str(logs), "--model", f"cassette:{cas}", "-o", str(tmp_path / "cur"),
                   "--baseline", str(base), "--no-progress")
    assert res.returncode == 1
    reg = json.loads((tmp_path / "cur" / "regression.json").read_text())
    assert {m["status"] for m in reg["metrics"]} == {"n/a", "ok"}
    assert reg["steps"]["regressed"] == 2
    assert all(e["why"] == ["changed, and the step has no ground truth"] for e in reg["steps"]["listed"])


def test_tolerance_parsing_and_bad_baselines(setup: dict[str, Path], tmp_path: Path) -> None:
    tol, box = parse_tolerances(["decision_making=0.05", "box=10"])
    assert tol == {**DEFAULT_TOLERANCES, "decision_making": 0.05} and box == 10.0
    for bad in ("decision_making", "nope=1", "errors=-1", "box=abc"):
        with pytest.raises(ToleranceError):
            parse_tolerances([bad])
    res = _run(setup, "oracle", tmp_path / "t", "--tolerance", "speed=1")
    assert res.returncode == 2 and "unknown metric 'speed'" in res.stderr and res.stderr.count("\n") == 1
    res = run_owmm("replay", str(setup["logs"]), "--model", "oracle", "-o", str(tmp_path / "b"),
                   "--baseline", str(tmp_path / "nothing"))
    assert res.returncode == 2 and "baseline is not a folder" in res.stderr
    (tmp_path / "half").mkdir()
    res = run_owmm("replay", str(setup["logs"]), "--model", "oracle", "-o", str(tmp_path / "c"),
                   "--baseline", str(tmp_path / "half"))
    assert res.returncode == 2 and "no summary.json" in res.stderr and "Traceback" not in res.stderr


def test_junit_marks_every_errored_episode_even_past_the_listed_errors() -> None:
    from xml.etree import ElementTree as ET

    from replayers.replay.report import render_junit
    listed = [{"episode_id": "a", "step": i, "error": "timeout"} for i in range(200)]
    summary = {"episode_ids": ["a", "b", "c"], "errors": listed, "errors_by_episode": {"a": 200, "b": 5},
               "skipped": []}
    root = ET.fromstring(render_junit(summary))
    cases = {c.get("name"): c for c in root.iter("testcase")}
    assert cases["a"].find("error") is not None and cases["b"].find("error") is not None
    error_b = cases["b"].find("error")
    assert error_b is not None and error_b.get("message") == "5 step(s) errored"
    assert cases["c"].find("error") is None
