"""`owmm replay` as a user meets it: --help, and one clear line for every bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.conftest import run_owmm
from tests.replay_support import make_logs


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_logs(tmp_path_factory.mktemp("cli_logs"), n=1, steps=2)[0]


def test_help_names_every_option() -> None:
    res = run_owmm("replay", "--help")
    assert res.returncode == 0
    for opt in ("--model", "--output", "--baseline", "--workers", "--ray", "--max-inflight", "--resume",
                "--strict", "--tolerance", "--model-option", "--progress", "--json"):
        assert opt in res.stdout, opt
    assert "fingerprint" in res.stdout and "regression" in res.stdout


@pytest.mark.parametrize("args, message", [
    (["--model", "gpt4"], "bad model spec 'gpt4': unknown kind"),
    (["--model", "cassette:/nonexistent/cas"], "is not a cassette"),
    (["--model", "oracle", "--workers", "0"], "--workers must be ≥ 1"),
    (["--model", "oracle", "--max-inflight", "0"], "--max-inflight must be ≥ 1"),
    (["--model", "oracle", "--model-option", "retries"], "--model-option 'retries': expected KEY=VALUE"),
    (["--model", "oracle", "--model-option", "retries=2"], "oracle model: unknown option retries"),
])
def test_bad_input_is_one_line_and_exit_2(log: Path, tmp_path: Path, args: list[str], message: str) -> None:
    res = run_owmm("replay", str(log), "-o", str(tmp_path / "run"), *args)
    assert res.returncode == 2, res.stdout + res.stderr
    assert res.stderr.startswith("owmm: error: ") and res.stderr.count("\n") == 1, res.stderr
    assert message in res.stderr
    assert not (tmp_path / "run").exists()          # nothing written for a refused run


def test_missing_inputs(tmp_path: Path) -> None:
    res = run_owmm("replay", str(tmp_path / "nope.mcap"), "--model", "oracle", "-o", str(tmp_path / "run"))
    assert res.returncode == 2 and f"{tmp_path / 'nope.mcap'}: no such file or folder" in res.stderr
    (tmp_path / "empty").mkdir()
    res = run_owmm("replay", str(tmp_path / "empty"), "--model", "oracle", "-o", str(tmp_path / "run"))
    assert res.returncode == 2 and "folder holds no episode log" in res.stderr
    res = run_owmm("replay", "--model", "oracle", "-o", str(tmp_path / "run"))
    assert res.returncode == 2 and "Missing argument" in res.stderr


def test_the_run_folder_is_not_replayed_as_input(log: Path, tmp_path: Path) -> None:
    folder = tmp_path / "work"
    folder.mkdir()
    (folder / "ep.mcap").write_bytes(log.read_bytes())
    # a first run inside the input folder leaves replay/*.mcap layers there …
    assert run_owmm("replay", str(folder), "--model", "oracle", "-o", str(folder / "run"),
                    "--no-progress").returncode == 0
    # … which a resumed run over the same folder must not take for episodes
    res = run_owmm("replay", str(folder), "--model", "oracle", "-o", str(folder / "run"), "--resume", "--json",
                   "--no-progress")
    assert res.returncode == 0, res.stderr
    assert '"episodes": 1' in res.stdout and '"skipped_logs": 0' in res.stdout


def test_floor_replays_the_trivial_baselines_beside_the_model(synthetic_log: Path, tmp_path: Path) -> None:
    import shutil
    work = tmp_path / "work"                 # the run folder inside the input folder: its replay
    work.mkdir()                             # layers must not become the baselines' inputs
    shutil.copy(synthetic_log, work / "z.mcap")
    run = work / "run"
    r = run_owmm("replay", str(work), "--model", "oracle", "-o", str(run), "--floor", "--no-progress")
    assert r.returncode == 0, r.stderr
    assert "the floor" in r.stdout and "baseline:center" in r.stdout and "baseline:random?seed=0" in r.stdout
    floor = json.loads((run / "floor.json").read_text())
    assert set(floor["metrics"]) == {"oracle", "baseline:center", "baseline:random?seed=0",
                                     "baseline:random-frame?seed=0", "baseline:blob",
                                     "baseline:colour-word"}    # no fitted one without a fit
    assert [f["name"] for f in floor["floors"]] == ["center", "random", "random-frame", "blob", "colour-word"]
    assert floor["fit"] is None and all(f["fitted_on"] is None for f in floor["floors"])
    assert floor["problems"] == []
    # summary.json carries the floor, and report.md shows it
    assert json.loads((run / "summary.json").read_text())["floor"] == floor
    assert "## The floor" in (run / "report.md").read_text() and "baseline:blob (floor)" in (run / "report.md").read_text()
    center, rand = floor["metrics"]["baseline:center"], floor["metrics"]["baseline:random?seed=0"]
    assert center["decision_making"]["rate"] == 1.0 > rand["decision_making"]["rate"]
    # each baseline is an ordinary run folder, scored like any model
    summary = json.loads((run / "floor" / "center" / "summary.json").read_text())
    assert summary["model"] == "baseline:center" and summary["metrics"] == center
    assert summary["counts"]["errors"] == 0 and summary["counts"]["episodes"] == 1
    assert summary["counts"]["steps"] == json.loads((run / "summary.json").read_text())["counts"]["steps"]
