"""The named steps of `export_sft` (replayers/sft/logs_to_dataset.py), each on its own."""

from __future__ import annotations

import json
import logging
from collections.abc import Iterator, Sequence
from pathlib import Path

import pytest

from owmm_logs.jobs import ProgressMeter
from replayers.replay.inputs import LogEntry, Skipped
from replayers.sft import logs_to_dataset as ltd
from replayers.sft.dataset_writer import DatasetWriter, EpisodeLines
from replayers.sft.logs_to_dataset import ExportError, ExportOptions, LogOutput
from replayers.sft.stats import ExportStats


def _entry(episode_id: str, split: str, steps: int = 3) -> LogEntry:
    return LogEntry(f"/logs/{episode_id}.mcap", episode_id, split, "scene", steps)


def _stats(picks: int, log: str | None = None) -> ExportStats:
    """Counts of `picks` exported pick samples (and `log` skipped, when given)."""
    stats = ExportStats()
    for _ in range(picks):
        stats.add_step("pick", None)
    if log is not None:
        stats.skip(log, "unreadable")
    return stats


def _lines(tag: str, count: int) -> EpisodeLines:
    return EpisodeLines(annotation=f"a-{tag}\n".encode(), samples=f"s-{tag}\n".encode(),
                        record={"episode_id": tag}, count=count)


@pytest.mark.parametrize("options, message", [
    (ExportOptions(output=Path("x"), box_format="cxcywh"), "box format 'cxcywh' is not one of"),
    (ExportOptions(output=Path("x"), shuffle_frames=-1), "integer ≥ 0, not -1"),
    (ExportOptions(output=Path("x"), shuffle_frames=True), "integer ≥ 0, not True"),
])
def test_check_options_refuses_what_cannot_be_written(options: ExportOptions, message: str) -> None:
    with pytest.raises(ExportError, match=message):
        ltd._check_options(options)


@pytest.mark.parametrize("seed", [None, 0, 7])
def test_check_options_takes_a_seed_or_the_logged_order(seed: int | None) -> None:
    ltd._check_options(ExportOptions(output=Path("x"), shuffle_frames=seed, box_format="xyxy"))


def test_skipped_stats_count_and_log_each_skipped_log(caplog: pytest.LogCaptureFixture) -> None:
    skipped = [Skipped("b.mcap", "truncated"), Skipped("a.mcap", "not a log")]
    with caplog.at_level(logging.INFO, logger=ltd.__name__):
        stats = ltd._skipped_stats(skipped)
    assert stats.skipped == [{"log": "b.mcap", "reason": "truncated"}, {"log": "a.mcap", "reason": "not a log"}]
    assert [r.getMessage() for r in caplog.records] == ["skipped b.mcap: truncated", "skipped a.mcap: not a log"]


def test_of_split_keeps_order_and_none_keeps_all() -> None:
    entries = [_entry("e2", "train"), _entry("e0", "test"), _entry("e1", "train")]
    assert [e.episode_id for e in ltd._of_split(entries, "train")] == ["e2", "e1"]
    assert ltd._of_split(entries, None) == entries
    assert ltd._of_split(entries, "val") == []


def test_nothing_to_export_names_the_splits_found_or_the_unreadable_logs() -> None:
    entries = [_entry("e0", "train"), _entry("e1", "test"), _entry("e2", "train")]
    assert str(ltd._nothing_to_export(entries, [], "val")) == \
        "no episode of split 'val' in the inputs (their splits: test, train)"
    bad = [Skipped("x.mcap", "truncated"), Skipped("y.mcap", "empty")]
    assert str(ltd._nothing_to_export([], bad, "val")) == "no episode log to export (2 unreadable; x.mcap: truncated)"
    assert str(ltd._nothing_to_export([], [], None)) == "no episode log to export"


def test_probe_inputs_sets_aside_an_unreadable_log_unless_strict(tmp_path: Path) -> None:
    (tmp_path / "bad.mcap").write_bytes(b"not a log")
    entries, skipped = ltd._probe_inputs([tmp_path], ExportOptions(output=tmp_path / "out"))
    assert entries == [] and [s.log for s in skipped] == [str(tmp_path / "bad.mcap")]
    with pytest.raises(ExportError, match="--strict stops on an unreadable log"):
        ltd._probe_inputs([tmp_path], ExportOptions(output=tmp_path / "out", strict=True))


def _take_all(writer: DatasetWriter, outputs: list[LogOutput], strict: bool, problems: list[str]) -> ExportStats:
    part = ExportStats()
    for out in outputs:
        ltd._take_output(writer, part, out, strict, problems)
    return part


def test_take_output_writes_lines_merges_counts_and_notes_problems(tmp_path: Path,
                                                                   caplog: pytest.LogCaptureFixture) -> None:
    outputs = [LogOutput(_lines("e0", 2), _stats(2)), LogOutput(None, _stats(0, "bad.mcap"), "bad.mcap: truncated"),
               LogOutput(_lines("e1", 1), _stats(1))]
    problems = ["earlier"]
    with caplog.at_level(logging.INFO, logger=ltd.__name__), \
            DatasetWriter(tmp_path, "d", shuffle_seed=0, box_format="xywh") as writer:
        part = _take_all(writer, outputs, strict=False, problems=problems)
        assert writer.samples == 3
    assert problems == ["earlier", "bad.mcap: truncated"]
    assert [r.getMessage() for r in caplog.records] == ["skipped bad.mcap: truncated"]
    assert part.samples["pick"] == 3 and part.skipped == [{"log": "bad.mcap", "reason": "unreadable"}]
    assert (tmp_path / "annotation.jsonl").read_bytes() == b"a-e0\na-e1\n"
    assert [json.loads(line)["episode_id"] for line in (tmp_path / "episodes.jsonl").read_text().splitlines()] == \
        ["e0", "e1"]


def test_take_output_stops_on_a_problem_under_strict(tmp_path: Path) -> None:
    problems: list[str] = []
    part = _stats(1)
    with DatasetWriter(tmp_path, "d", shuffle_seed=0, box_format="xywh") as writer:
        with pytest.raises(ExportError, match=r"^bad.mcap: truncated \(--strict stops on an unreadable log\)$"):
            ltd._take_output(writer, part, LogOutput(_lines("e0", 1), _stats(1), "bad.mcap: truncated"),
                             strict=True, problems=problems)
        assert writer.samples == 0
    assert problems == [] and part.samples["pick"] == 1          # nothing of the log was taken


def test_shard_stats_json_is_the_shard_own_or_the_run_merged() -> None:
    run = _stats(5)
    shard = ltd._shard_stats_json(run, _stats(2), images=4, sharded=True)
    assert shard["samples"] == 2 and shard["images"] == 4 and run.samples["pick"] == 5   # the run is untouched
    whole = ltd._shard_stats_json(run, _stats(2), images=9, sharded=False)
    assert whole["samples"] == 7 and whole["images"] == 9 and run.samples["pick"] == 7


def _done(picks: int, images: int, name: str) -> ltd._ShardDone:
    part = _stats(picks)
    return ltd._ShardDone(part, images, {name: {"length": picks}}, part.to_json(images))


def test_sharded_stats_json_totals_the_shards_and_lists_each() -> None:
    run = _stats(0, "bad.mcap")
    result = ltd._sharded_stats_json(run, [_done(2, 3, "d"), _done(4, 1, "d")])
    assert result["samples"] == 6 and result["images"] == 4
    assert result["skipped_logs"] == [{"log": "bad.mcap", "reason": "unreadable"}]
    assert result["shards"] == [{"name": "shard-00000", "samples": 2, "images": 3},
                                {"name": "shard-00001", "samples": 4, "images": 1}]


def test_sharded_meta_suffixes_each_entry_with_its_shard() -> None:
    meta = ltd._sharded_meta([_done(2, 3, "d"), _done(4, 1, "d")])
    assert meta == {"d_shard-00000": {"length": 2}, "d_shard-00001": {"length": 4}}
    assert list(meta) == ["d_shard-00000", "d_shard-00001"]


def test_write_shard_totals_writes_stats_and_meta(tmp_path: Path) -> None:
    done = [_done(2, 3, "d"), _done(1, 0, "d")]
    result = ltd._write_shard_totals(tmp_path, ExportStats(), done)
    assert json.loads((tmp_path / "stats.json").read_text()) == result
    assert set(json.loads((tmp_path / "meta.json").read_text())) == {"d_shard-00000", "d_shard-00001"}


def test_an_error_ends_the_outputs_before_the_folder_goes(synthetic_log: Path, tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """The log outputs (and so their workers) are ended while the dataset folder still exists."""
    ended_with_folder: list[bool] = []

    def outputs(logs: Sequence[str], steps: Sequence[int], root: Path, options: ExportOptions,
                meter: ProgressMeter) -> Iterator[LogOutput]:
        try:
            yield LogOutput(None, ExportStats(), f"{logs[0]}: broken")
            yield LogOutput(None, ExportStats())
        finally:
            ended_with_folder.append(root.is_dir())

    monkeypatch.setattr(ltd, "_outputs", outputs)
    with pytest.raises(ExportError, match="broken"):
        ltd.export_sft([synthetic_log], ExportOptions(output=tmp_path / "out", strict=True))
    assert ended_with_folder == [True]
    assert not (tmp_path / "out").exists()
