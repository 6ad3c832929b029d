"""The steps of `owmm synth` (recorders/synthesis_run.py), each on its own: the checks of a spec's
tables, splits, variety, export rules and ranges, and the run's resume check, clean-up,
plan, shard entries and manifest. (Whole runs: tests/test_record_parallel.py.)"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path
from typing import Any

import pytest

from owmm_logs.manifest import MANIFEST_SCHEMA, file_sha256
from recorders import synthesis_run as S
from recorders.pybullet_fetch.scenes import Variety
from recorders.record import RecordSpec

BASE = {"splits": [{"name": "train", "seeds": [0, 3]}]}


# --- the spec ---------------------------------------------------------------------------------
@pytest.mark.parametrize(("data", "message"), [
    ({"bogus": {}}, "unknown table [bogus] (known: camera, export, run, splits, variety)"),
    ({"run": 3}, "[run] must be a table"),
    ({"camera": {"fov": 1}}, "unknown key camera.fov (known: height, hfov, width)"),
    ({"export": {"zz": 1}}, "unknown key export.zz"),
])
def test_check_names_names_the_unknown_table_or_key(data: dict[str, Any], message: str) -> None:
    with pytest.raises(S.SynthSpecError, match="^" + re.escape(f"W: {message}")):
        S._check_names(data, "W")


def test_check_names_accepts_the_known_tables_and_keys() -> None:
    S._check_names({"run": {"policy": "oracle", "max_hop_m": 1.0}, "camera": {"width": 64},
                    "export": {"split": "train"}, "variety": {"x": 1}, **BASE}, "W")   # [variety]: checked later


def test_split_ranges_need_one_entry_and_name_the_bad_one() -> None:
    assert S._split_ranges([{"name": "train", "seeds": [0, 3]}, {"name": "test", "seeds": [5, 5]}], "W") == (
        S.SplitRange("train", 0, 3), S.SplitRange("test", 5, 5))
    not_lists: tuple[Any, ...] = (None, [], "train")
    for bad in not_lists:
        with pytest.raises(S.SynthSpecError, match="needs at least one"):
            S._split_ranges(bad, "W")
    with pytest.raises(S.SynthSpecError, match=r"^W: splits\[1\]\.name must be train or test, not 'dev'"):
        S._split_ranges([{"name": "train", "seeds": [0, 3]}, {"name": "dev", "seeds": [0, 1]}], "W")


def test_split_range_checks_the_name_before_the_seeds() -> None:
    with pytest.raises(S.SynthSpecError, match="name must be train or test, not None"):
        S._split_range(["train"], "w")
    with pytest.raises(S.SynthSpecError, match=r"seeds must be \[first, last\].*not \[3, 1\]"):
        S._split_range({"name": "test", "seeds": [3, 1]}, "w")


@pytest.mark.parametrize(("seeds", "ok"), [([0, 0], True), ([2, 9], True), ([3, 1], False), ([-1, 1], False),
                                           ([True, 1], False), ([0.0, 1], False), ([1], False), ((0, 1), False),
                                           (None, False)])
def test_is_seed_range(seeds: Any, ok: bool) -> None:
    assert S._is_seed_range(seeds) is ok


def test_variety_errors_name_the_table() -> None:
    assert S._variety({"object_kinds": 3}, "W") == Variety(object_kinds=3)
    for bad in ({"bad": 1}, {"object_kinds": 1}, 5):
        with pytest.raises(S.SynthSpecError, match=r"^W: \[variety\] "):
            S._variety(bad, "W")


def test_check_export_refuses_a_bad_box_format_and_contradicting_shuffles() -> None:
    S._check_export({}, "W")
    S._check_export({"box_format": "xyxy", "shuffle": True, "shuffle_frames": 2}, "W")
    with pytest.raises(S.SynthSpecError, match="box_format must be xywh or xyxy, not 'yy'"):
        S._check_export({"box_format": "yy"}, "W")
    with pytest.raises(S.SynthSpecError, match="contradict each other"):
        S._check_export({"shuffle": False, "shuffle_frames": 2}, "W")


@pytest.mark.parametrize(("changes", "message"), [
    ({"renderer": "vulkan"}, "run.renderer must be auto, tiny or egl, not 'vulkan'"),
    ({"shard_size": 0}, "run.shard_size must be >= 1"), ({"max_steps": 1001}, "run.max_steps 1 to 1000"),
    ({"width": 15}, "camera width/height"), ({"height": 4097}, "camera width/height"), ({"hfov": 171.0}, "hfov 1 to 170"),
    ({"max_hop_m": 10.5}, "run.max_hop_m must be"), ({"max_hop_m": 0.0}, "run.max_hop_m must be"),
])
def test_check_run_values_names_the_value_out_of_range(changes: dict[str, Any], message: str) -> None:
    from dataclasses import replace
    spec = S.SynthSpec(splits=(S.SplitRange("train", 0, 1),))
    S._check_run_values(spec, "W")
    with pytest.raises(S.SynthSpecError, match=re.escape(message)):
        S._check_run_values(replace(spec, **changes), "W")


def test_parse_spec_reports_the_first_fault_in_table_order() -> None:
    with pytest.raises(S.SynthSpecError, match="unknown key run.x"):      # before the missing splits
        S.parse_spec({"run": {"x": 1}})
    with pytest.raises(S.SynthSpecError, match="needs at least one"):      # before the bad variety
        S.parse_spec({"variety": {"bad": 1}})
    with pytest.raises(S.SynthSpecError, match=r"export\.all_steps must be a bool"):   # types before ranges
        S.parse_spec({"export": {"all_steps": 1}, "run": {"renderer": "x"}, **BASE})


# --- the run ----------------------------------------------------------------------------------
def test_check_same_spec_ignores_only_the_export_rules(tmp_path: Path) -> None:
    spec = S.parse_spec(BASE)
    copy = tmp_path / S.SPEC_COPY
    copy.write_text(json.dumps({**spec.to_json(), "export": {"split": "test"}}))
    S._check_same_spec(copy, spec.to_json(), tmp_path)
    other = S.parse_spec({**BASE, "run": {"max_steps": 5}})
    with pytest.raises(S.SynthSpecError, match="holds a run of another spec"):
        S._check_same_spec(copy, other.to_json(), tmp_path)
    copy.write_text("{not json")
    with pytest.raises(S.SynthSpecError, match="--overwrite"):
        S._check_same_spec(copy, spec.to_json(), tmp_path)


def test_remove_deletes_the_files_then_their_folders(tmp_path: Path) -> None:
    folder = tmp_path / "shard-00009"
    folder.mkdir()
    (folder / "a.mcap").write_bytes(b"x")
    keep = tmp_path / "keep.txt"
    keep.write_text("k")
    S._remove([folder / "a.mcap"], [folder])
    assert not folder.exists() and keep.exists()


def test_plan_makes_the_shard_folders_and_files_rows_under_their_shard(tmp_path: Path) -> None:
    spec = S.parse_spec({"splits": [{"name": "train", "seeds": [0, 2]}, {"name": "test", "seeds": [7, 7]}],
                         "run": {"shard_size": 2}})
    shards = spec.shards()
    plan = S._plan(shards, tmp_path, overwrite=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == [S.shard_name(i) for i in range(3)]
    assert [(j.split, j.seed) for j in plan.todo] == [("train", 0), ("train", 1), ("train", 2), ("test", 7)]
    assert plan.shard_of == {("train", 0): 0, ("train", 1): 0, ("train", 2): 1, ("test", 7): 2}
    assert plan.rows == {0: [], 1: [], 2: []} and plan.policies == []
    plan.add({"episode_id": "test-000007"}, "model-a")
    plan.add({"episode_id": "train-000002"}, "model-b")
    assert plan.rows == {0: [], 1: [{"episode_id": "train-000002"}], 2: [{"episode_id": "test-000007"}]}
    assert plan.policies == ["model-a", "model-b"]


def test_shard_entry_counts_the_episodes_and_digests_the_logs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    folder = tmp_path / S.shard_name(4)
    folder.mkdir()
    episodes: list[dict[str, Any]] = [{"file": "train-000001.mcap", "steps": 3, "outcome": "success", "check": "ok"},
                {"file": "train-000000.mcap", "steps": 5, "outcome": "failure", "check": "2 violation(s)"}]
    for e in episodes:
        (folder / e["file"]).write_bytes(e["file"].encode())
    seen: list[tuple[Path, str]] = []

    def fake_episodic(where: Path, rs: RecordSpec, rows: list[dict[str, Any]], policy: str) -> dict[str, Any]:
        seen.append((where, policy))
        return {"episodes": episodes, "scene_seeds": [0, 1]}
    monkeypatch.setattr(S, "write_episodic", fake_episodic)
    rs = RecordSpec("oracle", "train", 0, 2)
    entry = S._shard_entry(tmp_path, 4, rs, [], "model-a")
    assert seen == [(folder, "model-a")]
    logs = {e["file"]: file_sha256(folder / e["file"]) for e in episodes}
    digest = hashlib.sha256("".join(f"{n} {logs[n]}\n" for n in sorted(logs)).encode()).hexdigest()
    assert entry == {"name": S.shard_name(4), "split": "train", "seeds": [0, 1], "episodes": 2, "steps": 8,
                     "success": 1, "check_failures": 1, "digest": digest, "logs": logs}


def test_manifest_totals_the_shards_and_digests_their_digests() -> None:
    entries = [{"episodes": 2, "steps": 8, "success": 1, "digest": "aa"},
               {"episodes": 1, "steps": 4, "success": 1, "digest": "bb"}]
    m = S._manifest({"policy": "oracle"}, "model-a", entries)
    assert m["schema"] == MANIFEST_SCHEMA and m["policy"] == "model-a" and m["spec"] == {"policy": "oracle"}
    assert (m["episodes"], m["steps"], m["success"]) == (3, 12, 2) and m["shards"] is entries
    assert m["digest"] == hashlib.sha256(b"aa\nbb\n").hexdigest()
    assert S._manifest({}, "p", entries[::-1])["digest"] != m["digest"]          # shard order counts
