"""The run directory's crash-safe files: part files survive a write cut short."""

from __future__ import annotations

from pathlib import Path

from replayers.replay.rundir import JsonlAppender, episode_key, json_line, latest_by_step, read_jsonl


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
