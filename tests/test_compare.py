"""`owmm compare`: Table 1 over real replay runs (with their floor) and a record run."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.conftest import run_owmm
from tests.replay_support import make_logs


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("compare")
    make_logs(root / "logs", n=2, steps=4, size=64)
    out = {"oracle": root / "run_oracle", "random": root / "run_random", "rec": root / "rec"}
    r = run_owmm("replay", str(root / "logs"), "--model", "oracle", "-o", str(out["oracle"]), "--floor",
                 "--no-progress")
    assert r.returncode == 0, r.stderr
    r = run_owmm("replay", str(root / "logs"), "--model", "baseline:random?seed=3", "-o", str(out["random"]),
                 "--no-progress")
    assert r.returncode == 0, r.stderr
    r = run_owmm("record", "--policy", "oracle", "--split", "test", "--scene-seed", "2", "--episodes", "1",
                 "--max-steps", "2", "--width", "64", "--height", "64", "-o", str(out["rec"]))
    assert r.returncode in (0, 1) and (out["rec"] / "episodic.json").is_file(), r.stderr
    return out


def test_json_rows_are_the_runs_summaries(runs: dict[str, Path]) -> None:
    r = run_owmm("compare", str(runs["oracle"]), str(runs["random"]), str(runs["rec"]), "--json")
    assert r.returncode == 0, r.stderr
    table = json.loads(r.stdout)
    rows = table["single_step"]
    assert [(x["model"], x["floor"]) for x in rows] == [("oracle", False), ("baseline:center", True),
                                                        ("baseline:random?seed=0", True),
                                                        ("baseline:random-frame?seed=0", True), ("baseline:blob", True),
                                                        ("baseline:colour-word", True),
                                                        ("baseline:random?seed=3", True)]
    for row, run in ((rows[0], runs["oracle"]), (rows[6], runs["random"])):
        m = json.loads((run / "summary.json").read_text())["metrics"]
        assert row["decision_making"] == m["decision_making"]["rate"]
        assert row["image_retrieval"] == m["image_retrieval"]["rate"]
        assert row["grounding"]["navigation"]["mean"] == m["grounding"]["navigation"]["mean"]
    floor = json.loads((runs["oracle"] / "floor.json").read_text())["metrics"]
    assert rows[1]["grounding"]["object"]["mean"] == floor["baseline:center"]["grounding"]["object"]["mean"]
    assert rows[0]["decision_making"] == 1.0 and rows[6]["decision_making"] < 1.0
    assert all(x["time_per_step_s"] is None for x in rows)        # no model measured a latency here
    (ep,) = table["episodic"]
    rates = json.loads((runs["rec"] / "episodic.json").read_text())["rates"]
    assert ep["policy"] == "oracle" and ep["episodes"] == 1
    assert ep["strict"]["task_success"] == rates["strict"]["task_success"]


def test_markdown_is_table_1_and_the_episodic_table(runs: dict[str, Path]) -> None:
    r = run_owmm("compare", str(runs["oracle"]), str(runs["rec"]), "--markdown")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    header = next(x for x in lines if x.startswith("| Model"))
    assert "Ego-centric decision-making" in header and "navigation" in header and "Time per step" in header
    assert any(x.startswith("| oracle | ") and "100.0%" in x for x in lines)
    assert any(x.startswith("| baseline:center (floor) |") for x in lines)
    assert any(x.startswith("| Metric | oracle · strict | oracle · lenient |") for x in lines)
    assert any(x.startswith("| full task success |") for x in lines)
    plain = run_owmm("compare", str(runs["oracle"]))
    assert plain.returncode == 0 and "single-step evaluation" in plain.stdout


def test_a_folder_that_is_no_run_is_one_line_exit_2(tmp_path: Path, runs: dict[str, Path]) -> None:
    (tmp_path / "empty").mkdir()
    for args in ([str(tmp_path / "empty")], [str(tmp_path / "nope")], [str(runs["oracle"]), "--json", "--markdown"]):
        r = run_owmm("compare", *args)
        assert r.returncode == 2 and r.stderr.startswith("owmm: error: ") and r.stderr.count("\n") == 1, r.stderr


def test_compare_shows_n_intervals_hit_rate_and_iou(runs: dict[str, Path]) -> None:
    r = run_owmm("compare", str(runs["oracle"]), str(runs["random"]), "--json")
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)["single_step"]
    m = json.loads((runs["random"] / "summary.json").read_text())["metrics"]
    row = rows[-1]
    assert row["fitted_on"] is None and row["decision_making_count"] == m["decision_making"]["count"]
    assert row["decision_making_ci95"] == m["decision_making"]["ci95"]
    assert row["image_retrieval_ci95"] == m["image_retrieval"]["ci95"]
    for k in ("object", "receptacle", "navigation"):
        for key in ("ci95", "hit_rate", "hit_ci95", "hit_count", "iou_mean", "iou_std"):
            assert row["grounding"][k][key] == m["grounding"][k][key], (k, key)
    assert rows[0]["grounding"]["navigation"]["hit_rate"] == 1.0        # the oracle hits every box
    md = run_owmm("compare", str(runs["oracle"]), "--markdown").stdout.splitlines()
    header = next(x for x in md if x.startswith("| Model | Run | Measure"))
    assert all(h in header for h in ("| n |", "95% CI", "Hit rate", "Hit 95% CI", "IoU"))
    assert any(x.startswith("| oracle | ") and "| grounding: navigation |" in x and "100.0%" in x for x in md)
    assert any(x.startswith("| baseline:blob (floor) | ") and "| decision-making |" in x for x in md)
    plain = run_owmm("compare", str(runs["oracle"]))
    assert plain.returncode == 0 and "beyond the paper" in plain.stdout and "Hit rate" in plain.stdout
