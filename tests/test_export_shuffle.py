"""Per-sample scene-frame shuffling of training exports: the label follows its frame."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from replayers.sft import ExportOptions, export_sft
from replayers.sft.shuffle import frame_order
from tests.conftest import run_owmm
from tests.export_support import expert_logs, lines, tree_bytes


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return expert_logs(tmp_path_factory)


@pytest.fixture(scope="module")
def sets(logs: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("shuffle")
    plain, mixed = root / "plain", root / "mixed"
    export_sft([logs], ExportOptions(output=plain, split="train"))
    export_sft([logs], ExportOptions(output=mixed, split="train", shuffle_frames=3))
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
    after = lines(mixed / "annotation.jsonl")
    side = {s["id"]: s for s in lines(mixed / "samples.jsonl")}
    moved = searches = 0
    for row in after:
        old = before[row["id"]]
        assert row["image"][-1] == old["image"][-1]                        # the ego view stays Image-9
        assert sorted(row["image"][:-1]) == sorted(old["image"][:-1])
        moved += row["image"][:-1] != old["image"][:-1]
        answer = json.loads(row["conversations"][1]["value"])
        if answer["action"] == "search_scene_frame":
            searches += 1
            logged = side[row["id"]]["ground_truth"]["frame"]
            assert row["image"][int(answer["action_information"]) - 1] == old["image"][logged - 1]
            # the reasoning names the frame by its new number
            assert f"Image-{answer['action_information']}" in answer["reasoning"]
        # every Image-N the history mentions points at the image it meant before
        old_text, new_text = old["conversations"][0]["value"], row["conversations"][0]["value"]
        for a, b in zip(re.findall(r"chose Image-(\d)", old_text), re.findall(r"chose Image-(\d)", new_text)):
            assert row["image"][int(b) - 1] == old["image"][int(a) - 1]
    assert moved > len(after) // 2 and searches > 0


def test_samples_keep_the_logged_order_and_the_export_is_deterministic(sets: tuple[Path, Path], logs: Path,
                                                                       tmp_path: Path) -> None:
    plain, mixed = sets
    assert (plain / "samples.jsonl").read_bytes() == (mixed / "samples.jsonl").read_bytes()
    again = tmp_path / "again"
    export_sft([logs], ExportOptions(output=again, split="train", shuffle_frames=3))
    assert tree_bytes(again) == tree_bytes(mixed)


def test_a_test_split_keeps_its_order(logs: Path, tmp_path: Path) -> None:
    r = run_owmm("export-sft", str(logs), "-o", str(tmp_path / "t"), "--split", "test", "--shuffle-frames", "1")
    assert r.returncode == 2 and "--split train" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "t").exists()
