"""Single-step evaluation on an exported set scores exactly as on the logs it came from.

Both sides go through the replay's own scoring (`replay_step`, `summarize`): the logs
through `replay`, the dataset through its episodes read as logs (`DatasetEpisode`), and
both through `owmm replay` (logs, or `--dataset`).
Answers come from the oracle and from a cassette of an imperfect model recorded on the
dataset's questions — which only answer the logs' requests too because the dataset's
questions have the logged fingerprints (so these sets keep the logged frame order,
``shuffle_frames=None``). The labels are the default xywh; the oracle answers in the
convention it is parsed in, and the cassette's model answered xyxy, so it is replayed with
``box_format=xyxy`` on the dataset and on the logs alike.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from owmm_logs.vlm import load_model
from owmm_logs.vlm.base import Model, ModelRequest
from replayers.replay import ReplayOptions, replay
from replayers.replay.step import EpisodeContext, replay_step
from replayers.replay.summary import summarize
from replayers.sft import (
    DatasetEpisode,
    ExportOptions,
    Rules,
    dataset_episodes,
    export_sft,
    iter_dataset_steps,
)
from tests.export_support import NoisyModel, lines

SCORE_KEYS = ("decision", "retrieval", "grounding", "grounding_kind", "distance")


@pytest.fixture(scope="module")
def test_split(expert_logs: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sft") / "test"
    export_sft([expert_logs], ExportOptions(output=out, split="test", rules=Rules(all_steps=True), shuffle_frames=None))
    return out


@pytest.fixture(scope="module")
def key_steps(expert_logs: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sft") / "train"
    export_sft([expert_logs], ExportOptions(output=out, split="train", shuffle_frames=None))
    return out


@pytest.fixture(scope="module")
def cassette(test_split: Path, key_steps: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("cassette")
    model = load_model(f"cassette:{folder}", mode="record-new", model=NoisyModel())
    for ds in (test_split, key_steps):
        for s in iter_dataset_steps(ds):
            model.answer(ModelRequest(s.prompt, s.id, s.ground_truth))
    model.close()
    return folder


def score_dataset(dataset: Path, model: Model) -> list[dict[str, Any]]:
    """The replay's step records of every dataset sample."""
    records = []
    for entry in dataset_episodes(dataset):
        with DatasetEpisode(dataset, entry.episode_id) as ep:
            ctx = EpisodeContext.of(f"{dataset}#{entry.episode_id}", ep.episode, ep.scene_frames, ep.box_format)
            for step, history in ep.replay_steps():
                records.append(replay_step(ctx, step, history, model)[0])
    return records


def replay_logs(expert_logs: list[Path], spec: str, run: Path, **options: Any) -> list[dict[str, Any]]:
    replay([str(p) for p in expert_logs], ReplayOptions(model=spec, run_dir=run, progress=False, model_options=options))
    return lines(run / "steps.jsonl")


def _options(spec: str) -> dict[str, Any]:
    """The cassette's model answered xyxy: its answers are read so on any input."""
    return {} if spec == "oracle" else {"box_format": "xyxy"}


def _action(rec: dict[str, Any]) -> dict[str, Any]:
    """A step's parsed action (xyxy, whatever the answer's convention), without its 3D
    target: a dataset holds no depth."""
    return {k: v for k, v in rec["action"].items() if k != "target"}


def _summary(records: list[dict[str, Any]]) -> dict[str, Any]:
    return summarize(records, model_id="m", decoding={}, logs=0, episodes=[], skipped=[])


@pytest.mark.parametrize("spec", ["oracle", "cassette"])
def test_an_exported_test_split_scores_like_its_logs(spec: str, expert_logs: Path, test_split: Path, cassette: Path,
                                                     tmp_path: Path) -> None:
    model_spec = "oracle" if spec == "oracle" else f"cassette:{cassette}"
    from_logs = replay_logs(sorted(expert_logs.glob("test-*.mcap")), model_spec, tmp_path / "run", **_options(spec))
    model = load_model(model_spec, **_options(spec))
    try:
        from_set = score_dataset(test_split, model)
    finally:
        model.close()
    assert all(r["status"] == "ok" and r["fingerprint"]["drift"] == [] for r in from_set)
    assert [(r["episode_id"], r["step"]) for r in from_set] == [(r["episode_id"], r["step"]) for r in from_logs]
    for a, b in zip(from_set, from_logs):
        assert _action(a) == _action(b)
        if spec == "oracle":          # the labels' xywh on the dataset, the log's xyxy on the logs
            assert (a["answer"]["box_format"], b["answer"]["box_format"]) == ("xywh", "xyxy")
        else:
            assert a["answer"]["text"] == b["answer"]["text"]
            assert a["answer"]["box_format"] == b["answer"]["box_format"] == "xyxy"
        assert a["request_key"] == b["request_key"] and a["fingerprint"]["sent"] == b["fingerprint"]["logged"]
        assert {k: a["scores"][k] for k in SCORE_KEYS} == {k: b["scores"][k] for k in SCORE_KEYS}
        assert a["split"] == b["split"] == "test" and a["scene"] == b["scene"]
    ours, theirs = _summary(from_set), _summary(from_logs)
    assert ours["metrics"] == theirs["metrics"] and ours["by_split"].keys() == theirs["by_split"].keys()
    if spec == "oracle":
        assert ours["metrics"]["decision_making"]["rate"] == 1.0
    else:
        assert ours["metrics"]["decision_making"]["rate"] < 1.0        # the scores say something


def test_key_step_samples_score_like_the_same_steps_of_the_logs(expert_logs: Path, key_steps: Path, cassette: Path,
                                                                tmp_path: Path) -> None:
    from_logs = {(r["episode_id"], r["step"]): r
                 for r in replay_logs(sorted(expert_logs.glob("train-*.mcap")), f"cassette:{cassette}", tmp_path / "run",
                                      box_format="xyxy")}
    model = load_model(f"cassette:{cassette}", box_format="xyxy")
    try:
        from_set = score_dataset(key_steps, model)
    finally:
        model.close()
    assert from_set and len(from_set) < len(from_logs)         # a selection of the logged steps
    for a in from_set:
        b = from_logs[(a["episode_id"], a["step"])]
        assert b["status"] == "ok" and a["scores"] is not None
        assert {k: a["scores"][k] for k in SCORE_KEYS} == {k: b["scores"][k] for k in SCORE_KEYS}
    # the logs' other steps are not in the cassette: the dataset's questions are all it holds
    assert any(r["status"] == "error" for r in from_logs.values())


def test_a_damaged_image_shows_as_drift(test_split: Path, tmp_path: Path) -> None:
    import shutil
    copy = tmp_path / "copy"
    shutil.copytree(test_split, copy)
    row = json.loads((copy / "annotation.jsonl").read_text().splitlines()[0])
    ego = copy / row["image"][8]
    ego.write_bytes(ego.read_bytes()[:-1] + b"\x00")
    first = next(iter_dataset_steps(copy))
    assert first.prompt.fingerprint != first.logged_fingerprint
    model = load_model("oracle")
    recs = score_dataset(copy, model)
    assert recs[0]["fingerprint"]["drift"] == ["image 9"]


def test_owmm_replay_dataset_scores_the_exported_split(expert_logs: Path, test_split: Path, cassette: Path,
                                                       tmp_path: Path) -> None:
    from tests.conftest import run_owmm
    spec = f"cassette:{cassette}"
    r = run_owmm("replay", "--dataset", str(test_split), "--model", spec, "-o", str(tmp_path / "ds"), "-j", "2",
                 "--model-option", "box_format=xyxy", "--no-progress")
    assert r.returncode == 0, r.stderr
    s = run_owmm("replay", *[str(p) for p in sorted(expert_logs.glob("test-*.mcap"))], "--model", spec,
                 "-o", str(tmp_path / "logs"), "--no-progress")
    assert s.returncode == 0, s.stderr
    ours = json.loads((tmp_path / "ds" / "summary.json").read_text())
    theirs = json.loads((tmp_path / "logs" / "summary.json").read_text())
    assert ours["metrics"] == theirs["metrics"] and ours["counts"]["drifted"] == ours["counts"]["errors"] == 0
    assert ours["box_format"] == theirs["box_format"] == "xyxy"      # the option's; the logs' own
    assert json.loads((tmp_path / "ds" / "run.json").read_text())["box_format"] == "xyxy"
    # the same cassette read in the dataset's own convention misreads the model's boxes
    t = run_owmm("replay", "--dataset", str(test_split), "--model", spec, "-o", str(tmp_path / "as_labels"),
                 "--no-progress", "--json")
    misread = json.loads(t.stdout)
    assert misread["box_format"] == "xywh" and misread["metrics"] != ours["metrics"]
    assert ours["by_split"].keys() == theirs["by_split"].keys() == {"test"}
    assert ours["metrics"]["decision_making"]["rate"] < 1.0


@pytest.mark.parametrize("args,message", [
    (["--dataset", "{tmp}/nope"], "no such dataset folder"),
    (["{logs}", "--dataset", "{set}"], "not both"),
    ([], "Missing argument"),
])
def test_replay_dataset_bad_input(args: list[str], message: str, expert_logs: Path, test_split: Path,
                                  tmp_path: Path) -> None:
    from tests.conftest import run_owmm
    args = [a.format(tmp=tmp_path, logs=expert_logs, set=test_split) for a in args]
    r = run_owmm("replay", *args, "--model", "oracle", "-o", str(tmp_path / "run"))
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr


def test_replay_layer_of_a_key_step_dataset_keeps_every_replayed_step(expert_logs: Path, tmp_path: Path) -> None:
    """Key-step datasets skip steps; the replay layer must keep the source's indexes, gaps and all."""
    from owmm_logs.check import check_log
    from owmm_logs.reader import EpisodeReader
    sampled = tmp_path / "sampled"        # one pick / place frame: gaps between the kept steps
    export_sft([expert_logs], ExportOptions(output=sampled, split="train", rules=Rules(nav_per_phase=1, manip_frames=1)))
    run = tmp_path / "run"
    replay([], ReplayOptions(model="oracle", run_dir=run, dataset=sampled, progress=False))
    by_episode: dict[str, list[int]] = {}
    for line in (run / "steps.jsonl").read_text().splitlines():
        rec = json.loads(line)
        by_episode.setdefault(rec["episode_id"], []).append(rec["step"])
    assert any(steps != list(range(len(steps))) for steps in by_episode.values()), "no gaps to test"
    for layer in sorted((run / "replay").glob("*.mcap")):
        with EpisodeReader(layer) as r:
            assert [s.index for s in r] == by_episode[r.episode.extra["source_episode"]]
        assert check_log(layer) == []
