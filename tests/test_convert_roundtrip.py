"""Lossless re-import: a recorded episode taken through `rosbags-convert` (to a ROS 1 bag,
to rosbag2 directories) and back through `owmm convert` is the same episode — every
message at its own time, the same records, and the same oracle replay scores."""

from __future__ import annotations

import json
import subprocess
from collections import defaultdict
from pathlib import Path

import pytest

from owmm_logs import cdr, contract, rosmsg
from owmm_logs.check import check_log
from owmm_logs.digest import dumps
from owmm_logs.reader import EpisodeReader
from owmm_logs.writer import EpisodeWriter
from tests.conftest import console_tool, run_owmm


def _rosbags_convert() -> str:
    return console_tool("rosbags-convert", "rosbags")


def rosbags_convert(src: Path, dst: Path, *extra: str) -> Path:
    subprocess.run([_rosbags_convert(), "--src", str(src), "--dst", str(dst), *extra], check=True,
                   capture_output=True, timeout=120)
    return dst


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One simulated episode (paths, arm trajectories, targets, joint states and tf at full rate)."""
    folder = tmp_path_factory.mktemp("recorded")
    p = run_owmm("demo", "-o", str(folder), "--name", "ep")
    assert p.returncode == 0, p.stderr
    return folder / "ep.mcap"


def messages(log: Path) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list[tuple[int, bytes]]] = defaultdict(list)
    with EpisodeReader(log) as r:
        for m in r.iter_raw():
            out[m.topic].append((m.log_time, bytes(m.data)))
    return {t: sorted(v) for t, v in out.items()}


def scores(run: Path) -> list[tuple[int, int, int, str]]:
    rows = [json.loads(x) for x in (run / "steps.jsonl").read_text().splitlines() if x.strip()]
    return [(r["step"], r["start_ns"], r["end_ns"], json.dumps(r["scores"], sort_keys=True)) for r in rows]


def replay_scores(log: Path, run: Path) -> list[tuple[int, int, int, str]]:
    p = run_owmm("replay", str(log), "-m", "oracle", "-o", str(run), "--no-progress")
    assert p.returncode == 0, p.stderr
    return scores(run)


@pytest.fixture(scope="module")
def original_scores(recorded: Path) -> list[tuple[int, int, int, str]]:
    s = replay_scores(recorded, recorded.parent / "run")
    assert s and any('"decision": true' in row[3] for row in s)
    return s


@pytest.mark.parametrize("via", ["ros1", "rosbag2-sqlite3", "rosbag2-mcap"])
def test_round_trip_through_rosbags_convert_restores_the_episode(
        via: str, recorded: Path, original_scores: list[tuple[int, int, int, str]], tmp_path: Path) -> None:
    if via == "ros1":
        bag = rosbags_convert(recorded, tmp_path / "ep.bag")
    else:
        bag = rosbags_convert(recorded, tmp_path / "ep_bag", "--dst-storage", via.split("-")[1])
    out = tmp_path / "restored.mcap"
    p = run_owmm("convert", str(bag), "-o", str(out), "--json")
    assert p.returncode == 0, p.stderr
    rep = json.loads(p.stdout)
    assert rep["mode"] == "restore" and rep["check"] == [] and rep["ignored_topics"] == {}
    assert rep["format"] == ("rosbag1" if via == "ros1" else "rosbag2")
    chk = run_owmm("check", str(out))
    assert chk.returncode == 0, chk.stdout + chk.stderr

    # Every message of every topic, at its own log time, byte for byte (ROS 1 ones rebuilt).
    original, restored = messages(recorded), messages(out)
    assert set(restored) == set(original)
    for topic in (contract.DEPTH, contract.PATH, contract.ARM_TRAJECTORY, contract.TARGET, contract.JOINT_STATES,
                  contract.TF, contract.EPISODE_TOPIC, contract.RESULT_TOPIC):
        assert original[topic], topic                     # the recording has them at all
    assert restored == original
    with EpisodeReader(recorded) as a, EpisodeReader(out) as b:
        assert b.metadata == a.metadata                   # episode, result and index records
        assert b.episode.task and b.episode == a.episode
        assert [(s.index, s.start_ns, s.end_ns, s.record) for s in b] == \
               [(s.index, s.start_ns, s.end_ns, s.record) for s in a]

    assert replay_scores(out, tmp_path / "run_restored") == original_scores


def test_an_owmm_mcap_given_to_convert_is_restored_too(recorded: Path, tmp_path: Path) -> None:
    out = tmp_path / "again.mcap"
    p = run_owmm("convert", str(recorded), "-o", str(out))
    assert p.returncode == 0, p.stderr
    assert "restored the owmm episode" in p.stdout and "owmm check: ok" in p.stdout
    assert messages(out) == messages(recorded)


def test_restore_lists_the_topics_outside_the_contract(recorded: Path, tmp_path: Path) -> None:
    with_extra = tmp_path / "extra.mcap"
    battery = bytes(rosmsg.serialize(rosmsg.store_class("std_msgs/msg/Float32")(data=24.5), "std_msgs/msg/Float32"))
    with EpisodeReader(recorded) as r, EpisodeWriter(with_extra, r.episode) as w:
        w.register_topic("/battery", "std_msgs/msg/Float32")
        preamble = [(m.topic, m.log_time, bytes(m.data)) for t in sorted(contract.TOPICS)
                    for m in r.episode_messages(t)]
        w.copy_messages(preamble)
        for step in r:
            w.copy_messages([(m.topic, m.log_time, bytes(m.data)) for m in step.messages]
                            + [("/battery", step.end_ns, battery),
                               (contract.STEP, step.end_ns, bytes(cdr.encode_string(dumps(step.record))))],
                            (step.start_ns, step.end_ns))
        w.set_result("success")
    assert check_log(with_extra) == []
    bag = rosbags_convert(with_extra, tmp_path / "extra_bag")
    out = tmp_path / "o.mcap"
    p = run_owmm("convert", str(bag), "-o", str(out), "--json")
    assert p.returncode == 0, p.stderr
    rep = json.loads(p.stdout)
    assert rep["ignored_topics"] == {"/battery": "std_msgs/msg/Float32: not a topic of the owmm log contract"}
    with EpisodeReader(recorded) as r:
        assert rep["steps"] == len(r)
    text = run_owmm("convert", str(bag), "-o", str(tmp_path / "o2.mcap"))
    assert "ignored 1 topic(s): /battery (std_msgs/msg/Float32: not a topic" in text.stdout
    restored = messages(out)
    assert "/battery" not in restored and restored == {t: v for t, v in messages(with_extra).items()
                                                       if t != "/battery"}


def test_a_log_without_record_topics_converts_with_its_task_and_depth(recorded: Path, tmp_path: Path) -> None:
    """A ROS copy without /owmm/episode (a contract 1.0 log) is converted the sampled way,
    but takes the task from the requests and depth from the contract's topic, and names
    the topics it leaves out."""
    bag = rosbags_convert(recorded, tmp_path / "old.bag", "--exclude-topic", contract.EPISODE_TOPIC,
                          contract.RESULT_TOPIC)
    out = tmp_path / "o.mcap"
    p = run_owmm("convert", str(bag), "-o", str(out), "--json")
    rep = json.loads(p.stdout)
    assert rep["mode"] == "convert" and rep["steps_mode"] == "agent"
    assert rep["topics"]["depth"] == contract.DEPTH
    assert set(rep["ignored_topics"]) == {contract.PATH, contract.ARM_TRAJECTORY, contract.TARGET,
                                          contract.ANNOTATIONS, contract.MARKERS}
    assert "draws it again" in rep["ignored_topics"][contract.MARKERS]
    with EpisodeReader(recorded) as a, EpisodeReader(out) as b:
        assert b.episode.task == a.episode.task != ""
        assert len(b) == len(a) and all(s.depth is not None for s in b)
    assert p.returncode == 0 and rep["check"] == [], p.stderr


def test_a_1_0_mcap_log_is_restored_from_its_metadata(recorded: Path, tmp_path: Path) -> None:
    from tests.test_log_record_topics import RECORDS, copy_mcap
    old = copy_mcap(recorded, tmp_path / "old.mcap", edit=lambda t, d: None if t in RECORDS else d,
                    edit_metadata=lambda n, md: {**md, "contract_version": "1.0"}
                    if n == contract.EPISODE_METADATA else md)
    assert check_log(old) == []
    out = tmp_path / "o.mcap"
    p = run_owmm("convert", str(old), "-o", str(out), "--json")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["mode"] == "restore"
    with EpisodeReader(old) as a, EpisodeReader(out) as b:
        assert b.episode == a.episode and b.episode.contract_version == "1.0" and b.result == a.result
    restored = messages(out)
    assert {t: v for t, v in restored.items() if t not in RECORDS} == messages(old)


def test_a_malformed_episode_record_is_one_line_naming_the_input(recorded: Path, tmp_path: Path) -> None:
    from tests.test_log_record_topics import copy_mcap

    def gutted(topic: str, data: bytes) -> bytes:
        if topic != contract.EPISODE_TOPIC:
            return data
        return bytes(cdr.encode_string(dumps({"schema": contract.EPISODE_SCHEMA, "task": "x"})))

    bad = copy_mcap(recorded, tmp_path / "bad.mcap", metadata=False, edit=gutted)
    out = tmp_path / "o.mcap"
    p = run_owmm("convert", str(bad), "-o", str(out))
    assert p.returncode == 2 and not out.exists()
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and f"{bad}: malformed owmm.episode record" in lines[0], p.stderr
