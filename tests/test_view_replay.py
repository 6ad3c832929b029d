"""`owmm view --replay`: a replayed model's answers overlaid on the logged episode."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import TypeVar

import numpy as np
import pytest

from owmm_logs.reader import EpisodeReader
from replayers.view import entities as E
from replayers.view.ids import recording_id_for
from tests.conftest import run_owmm
from tests.view_support import (
    Recording,
    owmm_in_process,
    read_rrd,
    write_layer_from_log,
)

_T = TypeVar("_T")


def _present(value: _T | None) -> _T:
    """`value`, which the log must hold (a failed assertion when it does not)."""
    assert value is not None
    return value


MODEL = "fake-vlm"


@pytest.fixture(scope="module")
def log(synthetic_log: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("replayed") / "episode.mcap"
    shutil.copy(synthetic_log, path)
    return path


@pytest.fixture(scope="module")
def run_dir(log: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("run")
    write_layer_from_log(log, run, model=MODEL, shift=60.0)
    return run


@pytest.fixture(scope="module")
def overlaid(log: Path, run_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Recording:
    out = tmp_path_factory.mktemp("out") / "overlay.rrd"
    proc = run_owmm("view", str(log), "--replay", str(run_dir), "--save", str(out))
    assert proc.returncode == 0, proc.stderr
    return read_rrd(out)


def test_replayed_boxes_in_their_own_colour_labelled_with_the_model(overlaid: Recording, log: Path) -> None:
    with EpisodeReader(log) as r:
        steps = list(r)
        k = _present(steps[0].intrinsics)
    logged = overlaid[E.EGO_ACTION].rows_on("step", "Boxes2D:centers")
    replayed = overlaid[E.EGO_REPLAY].rows_on("step", "Boxes2D:centers")
    assert [t for t, _ in replayed] == [s.index for s in steps]
    for (_, a), (_, b), s in zip(logged, replayed, steps, strict=True):
        assert bool(a) == bool(b) == (_present(s.action).get("box") is not None)
        if a:   # moved right by 60 of 1000 (clipped at the image edge)
            x1, _, x2, _ = _present(s.action)["box"]
            expected = ((min(1000, x1 + 60) + min(1000, x2 + 60)) / 2000 - (x1 + x2) / 2000) * k.width
            assert b[0][0] - a[0][0] == pytest.approx(expected)
    labels = {v[0] for _, v in overlaid[E.EGO_REPLAY].rows_on("step", "Boxes2D:labels") if v}
    assert labels == {MODEL}
    colours = {v[0] for _, v in overlaid[E.EGO_REPLAY].rows_on("step", "Boxes2D:colors") if v}
    logged_colours = {v[0] for _, v in overlaid[E.EGO_ACTION].rows_on("step", "Boxes2D:colors") if v}
    assert colours and colours.isdisjoint(logged_colours)


def test_replayed_frames_text_and_scores(overlaid: Recording, log: Path) -> None:
    with EpisodeReader(log) as r:
        steps = list(r)
        n = len(r.scene_frames)
    for s in steps:
        if _present(s.action).get("kind") != "search_scene_frame":
            continue
        replayed = _present(s.action)["frame"] % n + 1
        marks = overlaid[E.scene_replay_retrieved(replayed)].rows_on("step", "Boxes2D:labels")
        assert marks[s.index][1] == [MODEL]
    answers = [v[0] for _, v in overlaid[E.TEXT_REPLAY_ANSWER].rows_on("step", "TextDocument:text")]
    assert answers == [f"answer of {MODEL} at {s.index}" for s in steps]
    summary = overlaid[E.TEXT_STEP].rows_on("step", "TextDocument:text")[1][1][0]
    assert f"Replay — {MODEL}" in summary
    grounding = overlaid[E.metric("replay", "grounding", True)].rows_on("step", "Scalars:scalars")
    assert [v[0] for _, v in grounding] == [0.9] * sum(_present(s.action).get("box") is not None for s in steps)
    assert E.metric("replay", "distance", False) in overlaid.entities
    assert overlaid.recording_id == recording_id_for("synth-7", MODEL) != "synth-7"


def test_with_the_real_replayer(log: Path, tmp_path: Path) -> None:
    """`owmm replay --model oracle` then `owmm view --replay`: the oracle's boxes are the logged ones."""
    run = tmp_path / "run"
    proc = run_owmm("replay", str(log), "--model", "oracle", "-o", str(run))
    assert proc.returncode == 0, proc.stderr
    out = tmp_path / "oracle.rrd"
    proc = run_owmm("view", str(log), "--replay", str(run), "--save", str(out))
    assert proc.returncode == 0, proc.stderr
    rec = read_rrd(out)
    logged = [v for _, v in rec[E.EGO_ACTION].rows_on("step", "Boxes2D:centers")]
    replayed = [v for _, v in rec[E.EGO_REPLAY].rows_on("step", "Boxes2D:centers")]
    assert [bool(v) for v in replayed] == [bool(v) for v in logged]
    for a, b in zip(logged, replayed, strict=True):
        if a:
            np.testing.assert_allclose(a, b)
    assert {v[0] for _, v in rec[E.EGO_REPLAY].rows_on("step", "Boxes2D:labels") if v} == {"oracle"}


@pytest.mark.parametrize("case", ["missing_run", "no_layer", "other_episode"])
def test_bad_replay_is_one_line_exit_2(case: str, log: Path, run_dir: Path, tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    if case == "missing_run":
        target, needle = tmp_path / "nope", "no such replay run"
    elif case == "no_layer":
        (tmp_path / "empty" / "replay").mkdir(parents=True)
        target, needle = tmp_path / "empty", "no replay of episode 'synth-7'"
    else:
        from recorders.synthetic import SyntheticSpec, write_synthetic_episode
        other = write_synthetic_episode(tmp_path / "other.mcap", SyntheticSpec(episode_id="other-1", seed=3, steps=2,
                                                                              width=64, height=64))
        target, needle = next((run_dir / "replay").glob("*.mcap")), "replays episode 'synth-7', not 'other-1'"
        log = other
    code, _out, err = owmm_in_process(capsys, "view", str(log), "--replay", str(target),
                                      "--save", str(tmp_path / "x.rrd"))
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert needle in lines[0]
    assert not (tmp_path / "x.rrd").exists()
