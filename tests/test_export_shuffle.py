"""Per-sample scene-frame shuffling, on by default in every split: the label follows its
frame, the sample's records describe the question it asks, and a replay of a shuffled set
asks exactly that question (nothing drifts)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from replayers.replay import ReplayOptions, replay
from replayers.sft import ExportOptions, export_sft, iter_dataset_steps
from replayers.sft.shuffle import frame_order
from tests.conftest import run_owmm
from tests.export_support import NoisyModel, lines, tree_bytes


@pytest.fixture(scope="module")
def sets(expert_logs: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("shuffle")
    plain, mixed = root / "plain", root / "mixed"
    export_sft([expert_logs], ExportOptions(output=plain, split="train", shuffle_frames=None))
    export_sft([expert_logs], ExportOptions(output=mixed, split="train", shuffle_frames=3))
    return plain, mixed


def test_orders_are_permutations_drawn_from_seed_and_sample() -> None:
    a = frame_order(3, "train-000000:4", 8)
    assert sorted(a) == list(range(8))
    assert a == frame_order(3, "train-000000:4", 8)
    assert len({tuple(frame_order(3, f"train-000000:{k}", 8)) for k in range(30)}) > 20   # per sample
    assert any(frame_order(4, f"e:{k}", 8) != frame_order(3, f"e:{k}", 8) for k in range(10))     # per seed


def test_the_ground_truth_frame_still_shows_the_same_image(sets: tuple[Path, Path]) -> None:
    plain, mixed = sets
    before = {r["id"]: r for r in lines(plain / "annotation.jsonl")}
    logged = {s["id"]: s for s in lines(plain / "samples.jsonl")}
    after = lines(mixed / "annotation.jsonl")
    side = {s["id"]: s for s in lines(mixed / "samples.jsonl")}
    moved = searches = 0
    for row in after:
        old, s = before[row["id"]], side[row["id"]]
        assert row["image"][-1] == old["image"][-1]                        # the ego view stays Image-9
        assert sorted(row["image"][:-1]) == sorted(old["image"][:-1])
        # scene_order names the logged frame each Image-N shows
        assert row["image"][:-1] == [old["image"][i - 1] for i in s["scene_order"]]
        moved += row["image"][:-1] != old["image"][:-1]
        answer = json.loads(row["conversations"][1]["value"])
        if answer["action"] == "search_scene_frame":
            searches += 1
            frame = int(answer["action_information"])
            # the sample's ground truth follows the shuffle: it is the label's frame …
            assert s["ground_truth"]["frame"] == frame
            # … which shows the image the logged frame showed
            assert row["image"][frame - 1] == old["image"][logged[row["id"]]["ground_truth"]["frame"] - 1]
            assert f"Image-{answer['action_information']}" in answer["reasoning"]   # named by its new number
            if s["action"] is not None and s["action"].get("kind") == "search_scene_frame":
                assert s["action"]["frame"] == s["scene_order"].index(logged[row["id"]]["action"]["frame"]) + 1
        # every Image-N the history mentions points at the image it meant before
        old_text, new_text = old["conversations"][0]["value"], row["conversations"][0]["value"]
        for a, b in zip(re.findall(r"chose Image-(\d)", old_text), re.findall(r"chose Image-(\d)", new_text)):
            assert row["image"][int(b) - 1] == old["image"][int(a) - 1]
    assert moved > len(after) // 2 and searches > 0


def test_samples_describe_the_shuffled_question_and_the_export_is_deterministic(sets: tuple[Path, Path],
                                                                                expert_logs: Path, tmp_path: Path) -> None:
    plain, mixed = sets
    logged = {s["id"]: s for s in lines(plain / "samples.jsonl")}
    for s in iter_dataset_steps(mixed):
        # the fingerprint a sample carries is that of its own (shuffled) question; the logged one is kept
        logged_fp = logged[s.id]["request"]["input_fingerprint"]
        assert s.logged_fingerprint == s.prompt.fingerprint and s.request["logged_input_fingerprint"] == logged_fp
        assert (s.logged_fingerprint == logged_fp) == (s.scene_order == tuple(range(1, 9)))
        assert [r["index"] for r in s.request["images"]] == list(range(1, 10))
    meta = json.loads((mixed / "meta.json").read_text())["owmm_sft_train"]
    assert meta["shuffle_frames"] == 3
    assert json.loads((plain / "meta.json").read_text())["owmm_sft_train"]["shuffle_frames"] is None
    assert all(s["scene_order"] is None for s in logged.values())
    again = tmp_path / "again"
    export_sft([expert_logs], ExportOptions(output=again, split="train", shuffle_frames=3))
    assert tree_bytes(again) == tree_bytes(mixed)


@pytest.fixture(scope="module")
def shuffled_test_split(expert_logs: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The test split exported with the defaults: every split is shuffled (seed 0), xywh labels."""
    out = tmp_path_factory.mktemp("shuffled") / "test"
    r = run_owmm("export-sft", str(expert_logs), "-o", str(out), "--split", "test", "--all-steps", "--no-progress")
    assert r.returncode == 0, r.stderr
    return out


def test_a_shuffled_export_replays_with_nothing_drifted(shuffled_test_split: Path, tmp_path: Path) -> None:
    """Its replay rebuilds each sample's own question: no step drifts, and the oracle
    (answering in the labels' xywh) is perfect."""
    out = shuffled_test_split
    meta = json.loads((out / "meta.json").read_text())["owmm_sft_test"]
    assert (meta["shuffle_frames"], meta["box_format"]) == (0, "xywh")
    assert sum(s["scene_order"] != list(range(1, 9)) for s in lines(out / "samples.jsonl")) > 0
    p = run_owmm("replay", "--dataset", str(out), "--model", "oracle", "-o", str(tmp_path / "run"),
                 "--no-progress", "--json")
    assert p.returncode == 0, p.stderr
    summary = json.loads(p.stdout)
    assert summary["counts"]["drifted"] == 0 and summary["counts"]["errors"] == 0 and summary["counts"]["steps"] > 0
    assert summary["metrics"]["decision_making"]["rate"] == 1.0 == summary["metrics"]["image_retrieval"]["rate"]
    assert all(g["mean"] > 0.999 for g in summary["metrics"]["grounding"].values() if g["count"])
    assert summary["box_format"] == "xywh"
    steps = lines(tmp_path / "run" / "steps.jsonl")
    assert all(r["fingerprint"]["drift"] == [] and r["fingerprint"]["sent"] == r["fingerprint"]["logged"]
               and r["answer"]["box_format"] == "xywh" for r in steps)


def test_an_imperfect_model_on_a_shuffled_export_is_scored_not_drifted(shuffled_test_split: Path) -> None:
    from replayers.replay.step import EpisodeContext, replay_step
    from replayers.sft import DatasetEpisode, dataset_episodes
    out, model, recs = shuffled_test_split, NoisyModel(), []
    for entry in dataset_episodes(out):
        with DatasetEpisode(out, entry.episode_id) as ep:
            ctx = EpisodeContext.of(entry.episode_id, ep.episode, ep.scene_frames, ep.box_format)
            recs += [replay_step(ctx, step, history, model)[0] for step, history in ep.replay_steps()]
    assert recs and all(r["status"] == "ok" and r["fingerprint"]["drift"] == [] for r in recs)
    assert any(r["scores"]["decision"] for r in recs) and not all(r["scores"]["decision"] for r in recs)
    assert any(r["scores"]["retrieval"] is False for r in recs) and any(r["scores"]["retrieval"] for r in recs)


def test_no_shuffle_keeps_the_logged_order(expert_logs: Path, sets: tuple[Path, Path], tmp_path: Path) -> None:
    plain, _ = sets
    r = run_owmm("export-sft", str(expert_logs), "-o", str(tmp_path / "t"), "--split", "train", "--no-shuffle",
                 "--no-progress")
    assert r.returncode == 0, r.stderr
    assert tree_bytes(tmp_path / "t") == tree_bytes(plain)
    s = run_owmm("export-sft", str(expert_logs), "-o", str(tmp_path / "seeded"), "--split", "train",
                 "--shuffle-frames", "3", "--no-progress")
    assert s.returncode == 0, s.stderr
    assert tree_bytes(tmp_path / "seeded") == tree_bytes(sets[1])


@pytest.mark.parametrize("args, message", [
    (["--no-shuffle", "--shuffle-frames", "1"], "contradict"),
    (["--box-format", "cxcywh"], "--box-format must be xywh or xyxy"),
])
def test_contradicting_or_unknown_options_are_one_line_exit_2(args: list[str], message: str, expert_logs: Path,
                                                              tmp_path: Path) -> None:
    r = run_owmm("export-sft", str(expert_logs), "-o", str(tmp_path / "t"), *args)
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "t").exists()


def _rewrite(root: Path, samples: list[dict], rows: list[dict]) -> None:
    """Write samples.jsonl and annotation.jsonl anew, and episodes.jsonl's offsets into them."""
    from owmm_logs.files import json_line
    side, ann = [json_line(x) for x in samples], [json_line(x) for x in rows]
    (root / "samples.jsonl").write_bytes(b"".join(side))
    (root / "annotation.jsonl").write_bytes(b"".join(ann))
    episodes, k, a_off, s_off = lines(root / "episodes.jsonl"), 0, 0, 0
    for ep in episodes:
        ep["annotation_offset"], ep["samples_offset"] = a_off, s_off
        a_off += sum(len(x) for x in ann[k:k + ep["samples"]])
        s_off += sum(len(x) for x in side[k:k + ep["samples"]])
        k += ep["samples"]
    (root / "episodes.jsonl").write_bytes(b"".join(json_line(e) for e in episodes))


def test_an_old_unshuffled_xyxy_export_still_reads(sets: tuple[Path, Path], tmp_path: Path) -> None:
    """A dataset written before these fields existed: xyxy labels, the logged order."""
    import shutil

    from owmm_logs.vlm.oracle import OracleModel
    plain, _ = sets
    old = tmp_path / "old"
    shutil.copytree(plain, old)
    samples, rows = lines(old / "samples.jsonl"), lines(old / "annotation.jsonl")
    truth = {x.id: x.ground_truth for x in iter_dataset_steps(plain)}
    for s, row in zip(samples, rows):
        del s["box_format"], s["scene_order"]
        row["conversations"][1]["value"] = OracleModel().text_for(truth[s["id"]], s["id"], box_format="xyxy")
    _rewrite(old, samples, rows)
    episodes = lines(old / "episodes.jsonl")
    for ep in episodes:
        del ep["box_format"], ep["shuffle_frames"]
    (old / "episodes.jsonl").write_text("".join(json.dumps(e) + "\n" for e in episodes))
    meta = json.loads((old / "meta.json").read_text())
    for entry in meta.values():
        del entry["box_format"], entry["shuffle_frames"]
    (old / "meta.json").write_text(json.dumps(meta))
    read = list(iter_dataset_steps(old))
    assert read and all(s.box_format == "xyxy" and s.scene_order is None and s.label.valid for s in read)
    run = replay([], ReplayOptions(model="oracle", run_dir=tmp_path / "run", dataset=old, progress=False))
    assert run.summary["box_format"] == "xyxy" and run.summary["counts"]["drifted"] == 0
    assert run.summary["metrics"]["decision_making"]["rate"] == 1.0
    assert all(g["mean"] > 0.999 for g in run.summary["metrics"]["grounding"].values() if g["count"])


def test_a_synthesis_specs_export_rules_choose_them_too(expert_logs: Path, tmp_path: Path) -> None:
    """``[export] box_format = "xyxy"`` / ``shuffle = false`` / ``shuffle_frames = N`` in an
    `owmm synth` spec apply as the options would; the command line wins."""
    from recorders.synthesis_run import SynthSpecError, parse_spec
    shard = tmp_path / "run" / "shard-00000"
    shard.mkdir(parents=True)
    (shard / "test-000000.mcap").write_bytes((expert_logs / "test-000000.mcap").read_bytes())

    def manifest(export: dict) -> Path:
        path = tmp_path / "run" / "manifest.json"
        path.write_text(json.dumps({"schema": "owmm.synth_manifest/1", "spec": {"export": export},
                                    "shards": [{"name": "shard-00000", "logs": {"test-000000.mcap": ""}}]}))
        return path

    for export, extra, want in (({"box_format": "xyxy", "shuffle": False}, [], ("xyxy", None)),
                                ({"shuffle_frames": 5}, [], ("xywh", 5)),
                                ({"box_format": "xyxy", "shuffle": False}, ["--box-format", "xywh",
                                                                           "--shuffle-frames", "2"], ("xywh", 2))):
        out = tmp_path / f"out{len(list(tmp_path.iterdir()))}"
        r = run_owmm("export-sft", str(manifest(export)), "-o", str(out), "--no-progress", *extra)
        assert r.returncode == 0, r.stderr
        meta = next(iter(json.loads((out / "meta.json").read_text()).values()))
        assert (meta["box_format"], meta["shuffle_frames"]) == want
    base = {"splits": [{"name": "test", "seeds": [0, 0]}]}
    assert parse_spec({**base, "export": {"box_format": "xyxy", "shuffle": False}}).export == \
        {"box_format": "xyxy", "shuffle": False}
    for bad in ({"box_format": "ltrb"}, {"shuffle": False, "shuffle_frames": 1}, {"shuffle": "no"}):
        with pytest.raises(SynthSpecError):
            parse_spec({**base, "export": bad})
