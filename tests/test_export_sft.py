"""`owmm export-sft` end to end, on simulated expert episodes: format, bytes, determinism, CLI."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import TypeVar

import pytest

from owmm_logs.agent.parse import format_answer, parse_action
from owmm_logs.agent.prompt import prompt_from_record
from owmm_logs.agent.types import PromptImage
from owmm_logs.contract import ACTIONS, RGB, SCENE_IMAGES
from owmm_logs.digest import sha256_hex
from owmm_logs.reader import EpisodeReader
from replayers.sft import ExportOptions, Rules, export_sft, iter_dataset_steps
from replayers.sft.select import REASONS
from tests.conftest import run_owmm
from tests.export_support import lines, tree_bytes

_T = TypeVar("_T")


def _present(value: _T | None) -> _T:
    """`value`, which the log must hold (a failed assertion when it does not)."""
    assert value is not None
    return value


@pytest.fixture(scope="module")
def dataset(expert_logs: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sft") / "train"
    export_sft([expert_logs], ExportOptions(output=out, split="train"))
    return out


def test_annotation_is_internvl_multi_image_chat(dataset: Path) -> None:
    meta = json.loads((dataset / "meta.json").read_text())
    rows = lines(dataset / "annotation.jsonl")
    # InternVL's keys, and how the samples were written: the authors' xywh labels, frames shuffled (seed 0)
    assert meta == {"owmm_sft_train": {"root": ".", "annotation": "annotation.jsonl", "data_augment": False,
                                       "repeat_time": 1, "length": len(rows), "box_format": "xywh",
                                       "shuffle_frames": 0, "image_variant": "head_rgb"}}
    def order(sid: str) -> tuple[str, int]:
        episode, _, step = sid.rpartition(":")
        return episode, int(step)
    assert rows and [r["id"] for r in rows] == sorted((r["id"] for r in rows), key=order)  # episodes, then steps
    for r in rows:
        assert set(r) == {"id", "image", "height", "width", "width_list", "height_list", "conversations"}
        assert len(r["image"]) == 9 and r["width_list"] == [160] * 9 and r["height_list"] == [160] * 9
        assert r["width"] == r["width_list"] and r["height"] == r["height_list"]
        human, gpt = r["conversations"]
        assert human["from"] == "human" and gpt["from"] == "gpt"
        assert human["value"].count("<image>") == 9
        assert all(f"Image-{i}:<image>" in human["value"] for i in range(1, 10))
        answer = json.loads(gpt["value"])
        assert list(answer) == ["reasoning", "action", "action_information", "summarization"]
        assert parse_action(gpt["value"], box_format="xywh").valid


def test_samples_are_the_logged_question_and_the_ground_truth_answer(dataset: Path, expert_logs: Path) -> None:
    """Each sample is the logged question with its scene frames in the sample's own order
    (`scene_order`, every Image-N of the history following its frame), and the logged
    ground truth, its frame renumbered likewise, as an xywh label."""
    from dataclasses import replace

    from owmm_logs.agent.prompt import build_prompt
    from replayers.sft.shuffle import remap
    rows = {r["id"]: r for r in lines(dataset / "annotation.jsonl")}
    side = lines(dataset / "samples.jsonl")
    assert [s["id"] for s in side] == list(rows)
    reordered = 0
    for s in side:
        with EpisodeReader(expert_logs / f"{s['episode_id']}.mcap") as r:
            step = r.step(s["step"])
            scene = [PromptImage(f.data, f.format, "scene", f.index, SCENE_IMAGES, f.stamp_ns) for f in r.scene_frames]
        ego = PromptImage(_present(step.rgb_bytes), "png", "ego", 9, RGB, step.rgb_stamp_ns or 0)
        logged = prompt_from_record(_present(step.request), scene + [ego])
        assert logged.fingerprint == _present(step.request)["input_fingerprint"] == s["request"]["logged_input_fingerprint"]
        order = s["scene_order"]
        assert sorted(order) == list(range(1, 9)) and s["box_format"] == "xywh"
        reordered += order != sorted(order)
        new_index = {old: new for new, old in enumerate(order, start=1)}
        by_index = {img.index: img for img in scene}
        asked = build_prompt(_present(step.request)["task"], [replace(by_index[i], index=k) for k, i in enumerate(order, 1)],
                             ego, remap(_present(step.request)["history"], new_index))
        row = rows[s["id"]]
        assert row["conversations"][0]["value"] == asked.text and s["request"]["input_fingerprint"] == asked.fingerprint
        gt = _present(step.ground_truth)
        frame = new_index[gt.frame] if gt.frame is not None else None
        assert s["ground_truth"]["frame"] == frame and s["ground_truth"]["box"] == (list(gt.box) if gt.box else None)
        assert s["split"] == "train" and s["scene"] == s["episode_id"]
        assert row["conversations"][1]["value"] == format_answer(
            gt.action, box=gt.box, frame=frame, reasoning=remap(gt.extra["reasoning"], new_index),
            summarization=remap(gt.extra["summarization"], new_index), box_format="xywh")
        # every referenced image exists and holds the logged bytes, in the sample's order
        logged_bytes = [by_index[i].data for i in order] + [step.rgb_bytes]
        assert [(dataset / p).read_bytes() for p in row["image"]] == logged_bytes
    assert reordered > len(side) // 2


def test_images_are_stored_once_by_digest(dataset: Path) -> None:
    files = sorted(p for p in (dataset / "images").rglob("*") if p.is_file())
    referenced = {p for r in lines(dataset / "annotation.jsonl") for p in r["image"]}
    assert {str(p.relative_to(dataset)) for p in files} == referenced
    for p in files:
        digest = sha256_hex(p.read_bytes())
        assert p.name == f"{digest}.png" and p.parent.name == digest[:2]
    stats = json.loads((dataset / "stats.json").read_text())
    assert stats["images"] == len(files) < 9 * stats["samples"]   # the scene frames are shared


def test_rebuilt_prompts_reproduce_the_logged_fingerprints(dataset: Path) -> None:
    samples = list(iter_dataset_steps(dataset))
    rows = lines(dataset / "annotation.jsonl")
    assert [s.id for s in samples] == [r["id"] for r in rows]
    for s, row in zip(samples, rows):
        assert s.prompt.fingerprint == s.logged_fingerprint
        assert s.prompt.text == row["conversations"][0]["value"] and s.answer == row["conversations"][1]["value"]
        assert s.split == "train" and s.ground_truth.action in ACTIONS


@pytest.mark.parametrize("box_format", ["xywh", "xyxy"])
def test_labels_are_written_and_read_back_in_either_box_format(box_format: str, expert_logs: Path, tmp_path: Path) -> None:
    """The authors' labels are [[x, y, w, h]] (the default), the prompt's format [[x1, y1, x2, y2]]:
    either way the dataset says which (meta.json, each sample's and episode's record), and
    its reader gives the ground truth's xyxy box back from the label."""
    out = tmp_path / box_format
    r = run_owmm("export-sft", str(expert_logs), "-o", str(out), "--split", "train", "--box-format", box_format,
                 "--no-progress")
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "meta.json").read_text())["owmm_sft_train"]["box_format"] == box_format
    assert {e["box_format"] for e in lines(out / "episodes.jsonl")} == {box_format}
    boxes = 0
    for s in iter_dataset_steps(out):
        assert s.box_format == box_format
        label = s.label
        assert label.valid and label.kind == s.ground_truth.action and label.frame == s.ground_truth.frame
        if s.ground_truth.box is not None:
            boxes += 1
            assert label.box == tuple(float(int(v + 0.5)) for v in s.ground_truth.box)     # integer corners
            info = json.loads(json.loads(s.answer)["action_information"])[0]
            x1, y1, x2, y2 = label.box
            assert info == ([x1, y1, x2 - x1, y2 - y1] if box_format == "xywh" else [x1, y1, x2, y2])
    assert boxes > 0


def test_stats_count_every_logged_step_once(dataset: Path, expert_logs: Path) -> None:
    stats = json.loads((dataset / "stats.json").read_text())
    logged = 0
    for p in sorted(expert_logs.glob("train-*.mcap")):
        with EpisodeReader(p) as r:
            logged += len(r)
    assert stats["steps"] == logged
    assert stats["samples"] == sum(stats["by_action"].values()) == len(lines(dataset / "annotation.jsonl"))
    assert stats["steps"] == stats["samples"] + sum(stats["dropped"].values())
    assert set(stats["dropped"]) == set(REASONS)
    assert all(stats["by_action"][a] > 0 for a in ACTIONS)
    assert sum(stats["dropped"].values()) > 0
    assert stats["episodes"]["read"] == 3 and stats["episodes"]["other_split"] == 2


def test_kept_samples_obey_the_selection_rules(dataset: Path, expert_logs: Path) -> None:
    """Checked from the logs, independently of the selection code."""
    from owmm_logs.agent.backproject import project
    kept: dict[str, set[int]] = {}
    for s in lines(dataset / "samples.jsonl"):
        kept.setdefault(s["episode_id"], set()).add(s["step"])
    for eid, steps in kept.items():
        with EpisodeReader(expert_logs / f"{eid}.mcap") as r:
            all_steps = list(r)
        phases = [st.record["phase"] for st in all_steps]
        picked = any(st.record["phase"] == "pick" and st.outcome == "ok" for st in all_steps)
        placed = any(st.record["phase"] == "place" and st.outcome == "ok" for st in all_steps)
        for k in steps:
            st = all_steps[k]
            gt = _present(st.ground_truth)
            assert st.outcome in ("ok", "in_progress")
            if gt.action == "search_scene_frame":            # searches at phase starts
                assert k == 0 or phases[k - 1] != phases[k]
            if gt.action in ("pick", "place"):               # the first three frames of each
                assert k < 3 or any(phases[j] != phases[k] for j in range(k - 3, k))
            assert picked if phases[k] in ("search_source", "nav_source", "pick") else placed
            if gt.box is not None:
                assert project(_present(gt.point), _present(st.intrinsics), _present(st.camera_pose)) is not None
        # of a phase's repeated searches, only the first is kept
        for k in range(1, len(all_steps)):
            if phases[k] == phases[k - 1] and _present(all_steps[k].ground_truth).action == "search_scene_frame":
                assert k not in steps


def test_the_same_logs_give_the_same_bytes(expert_logs: Path, dataset: Path, tmp_path: Path) -> None:
    files = sorted(expert_logs.glob("*.mcap"), reverse=True)     # another order on the command line
    copy = tmp_path / "again"
    export_sft([str(f) for f in files], ExportOptions(output=copy, split="train"))
    assert tree_bytes(copy) == tree_bytes(dataset)


def test_all_steps_keeps_every_labelled_step_and_root_prefix(expert_logs: Path, tmp_path: Path) -> None:
    out = tmp_path / "all"
    res = export_sft([expert_logs], ExportOptions(output=out, rules=Rules(all_steps=True), root="/data/owmm/"))
    assert res.stats["samples"] == res.stats["steps"] and not any(res.stats["dropped"].values())
    meta = json.loads((out / "meta.json").read_text())
    assert meta["owmm_sft"]["root"] == "/data/owmm/" and meta["owmm_sft"]["annotation"] == "/data/owmm/annotation.jsonl"


def test_cli_prints_the_tables_and_writes_the_dataset(expert_logs: Path, tmp_path: Path) -> None:
    out = tmp_path / "cli"
    r = run_owmm("export-sft", str(expert_logs), "-o", str(out), "--split", "test", "--nav-per-phase", "1")
    assert r.returncode == 0, r.stderr
    for word in ("search_scene_frame", "nav_to_point", "pick", "place", "total"):
        assert word in r.stdout
    assert "export-sft" in r.stderr and "steps" in r.stderr            # the progress bar
    side = lines(out / "samples.jsonl")
    assert json.loads((out / "meta.json").read_text())["owmm_sft_test"]["length"] == len(side) > 0
    waypoints = [(s["episode_id"], s["phase"]) for s in side if s["ground_truth"]["action"] == "nav_to_point"]
    assert waypoints and len(waypoints) == len(set(waypoints))         # --nav-per-phase 1
    j = run_owmm("export-sft", str(expert_logs / "test-000000.mcap"), "-o", str(tmp_path / "j"), "--json", "--no-progress")
    assert j.returncode == 0 and j.stderr == ""
    assert json.loads(j.stdout) == json.loads((tmp_path / "j" / "stats.json").read_text())


@pytest.mark.parametrize("case", ["missing", "not_empty", "split", "not_a_log", "bad_option"])
def test_bad_input_is_one_line_and_exit_2(case: str, expert_logs: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    args = [str(expert_logs), "-o", str(out)]
    if case == "missing":
        args[0] = str(tmp_path / "nope")
    elif case == "not_empty":
        out.mkdir()
        (out / "x.txt").write_text("mine")
    elif case == "split":
        args += ["--split", "val"]
    elif case == "not_a_log":
        bad = tmp_path / "bad.mcap"
        bad.write_bytes(b"not an mcap")
        args = [str(bad), "-o", str(out)]
    else:
        args += ["--nav-per-phase", "0"]
    r = run_owmm("export-sft", *args)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    if case != "bad_option":
        assert len(r.stderr.strip().splitlines()) == 1 and r.stderr.startswith("owmm: error: ")
    if case == "not_empty":
        assert (out / "x.txt").read_text() == "mine" and sorted(p.name for p in out.iterdir()) == ["x.txt"]
    if case == "split":
        assert "'val'" in r.stderr and "test, train" in r.stderr


def test_an_unreadable_log_is_skipped_with_its_reason_or_stops_strict(expert_logs: Path, tmp_path: Path) -> None:
    folder = tmp_path / "mixed"
    folder.mkdir()
    shutil.copy(expert_logs / "test-000000.mcap", folder / "a.mcap")
    (folder / "b.mcap").write_bytes((expert_logs / "test-000001.mcap").read_bytes()[:5000])   # truncated
    r = run_owmm("export-sft", str(folder), "-o", str(tmp_path / "out"), "--no-progress")
    assert r.returncode == 0
    assert "owmm: warning: skipped" in r.stderr and "b.mcap" in r.stderr and "truncated" in r.stderr
    stats = json.loads((tmp_path / "out" / "stats.json").read_text())
    assert stats["samples"] > 0 and [s["log"].endswith("b.mcap") for s in stats["skipped_logs"]] == [True]
    s = run_owmm("export-sft", str(folder), "-o", str(tmp_path / "strict"), "--strict")
    assert s.returncode == 2 and "b.mcap" in s.stderr and "--strict" in s.stderr


def test_the_export_logs_each_skipped_log(expert_logs: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    import logging
    folder = tmp_path / "mixed"
    folder.mkdir()
    shutil.copy(expert_logs / "test-000000.mcap", folder / "a.mcap")
    (folder / "b.mcap").write_bytes((expert_logs / "test-000001.mcap").read_bytes()[:5000])   # truncated
    with caplog.at_level(logging.INFO, logger="replayers.sft.logs_to_dataset"):
        result = export_sft([folder], ExportOptions(output=tmp_path / "out"))
    skipped = [r.getMessage() for r in caplog.records if r.name == "replayers.sft.logs_to_dataset"]
    assert len(skipped) == 1 and "b.mcap" in skipped[0] and "truncated" in skipped[0]
    assert len(result.problems) == 1


def test_memory_does_not_grow_with_the_number_of_logs(expert_logs: Path, tmp_path: Path) -> None:
    """The peak is one episode's worth: exporting every log costs about what the
    longest one alone does (each is read, selected and written before the next)."""
    import tracemalloc

    def peak(inputs: list[Path], out: Path) -> int:
        tracemalloc.start()
        try:
            export_sft(inputs, ExportOptions(output=out))
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    files = sorted(expert_logs.glob("*.mcap"))
    longest = max(files, key=lambda p: p.stat().st_size)
    one = peak([longest], tmp_path / "one")
    every = peak(files, tmp_path / "every")
    assert every < 1.3 * one + 2_000_000, (one, every)
