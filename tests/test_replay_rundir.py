"""The run directory's crash-safe files: part files survive a write cut short."""

from __future__ import annotations

from pathlib import Path

from replayers.replay.rundir import (
    JsonlAppender,
    episode_key,
    json_line,
    latest_by_step,
    read_jsonl,
)


def test_a_half_written_last_line_is_dropped_and_cut_before_appending(tmp_path: Path) -> None:
    part = tmp_path / "ep.jsonl"
    part.write_bytes(json_line({"step": 0, "status": "ok"}) + b'{"step": 1, "stat')    # killed mid-line
    assert list(read_jsonl(part)) == [{"step": 0, "status": "ok"}]
    with JsonlAppender(part) as out:
        out.write({"step": 1, "status": "error"})
        out.write({"step": 1, "status": "ok"})                   # a retry supersedes the error
    assert part.read_bytes().count(b"\n") == 3
    assert latest_by_step(read_jsonl(part)) == [{"step": 0, "status": "ok"}, {"step": 1, "status": "ok"}]
    assert list(read_jsonl(tmp_path / "missing.jsonl")) == []


def test_json_lines_are_canonical() -> None:
    assert json_line({"b": 1, "a": [1.5, None, "é"]}) == '{"a":[1.5,null,"é"],"b":1}\n'.encode()


def test_episode_keys_are_file_names() -> None:
    assert episode_key("synthetic-0001") == "synthetic-0001"
    odd = episode_key("run 3/ep:7")
    assert "/" not in odd and " " not in odd and odd.startswith("run_3_ep_7-")
    assert episode_key("run 3/ep:7") != episode_key("run_3/ep:7")
    assert not episode_key("../x").startswith(".")


def test_find_layer_follows_a_renamed_layer_by_its_record(tmp_path: Path) -> None:
    """The view's overlay and `owmm serve` find an episode's layer under its key, or, when
    the file was renamed, by the source episode its record names."""
    from replayers.replay import ReplayOptions, replay
    from replayers.replay.rundir import RunDir, episode_key
    from tests.replay_support import make_logs
    logs = make_logs(tmp_path / "logs", n=2, steps=2)
    replay(logs, ReplayOptions(model="oracle", run_dir=tmp_path / "run", progress=False))
    run = RunDir(tmp_path / "run")
    ids = sorted(p.stem for p in run.layers.glob("*.mcap"))
    assert len(ids) == 2
    from owmm_logs.reader import EpisodeReader
    with EpisodeReader(run.layers / f"{ids[0]}.mcap") as r:
        eid = r.episode.extra["source_episode"]
    assert run.find_layer(eid) == run.layer(episode_key(eid))
    moved = run.layers / "renamed.mcap"
    run.layer(episode_key(eid)).rename(moved)
    assert run.find_layer(eid) == moved
    assert run.find_layer("no-such-episode") is None
