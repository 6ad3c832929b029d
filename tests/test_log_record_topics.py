"""Contract 1.1: the latched /owmm/episode and /owmm/result topics repeat the metadata
records, so that a log whose metadata a ROS tool dropped is still an episode — for the
reader, `owmm check`, `owmm info` and `owmm recover` — while 1.0 logs stay valid."""

from __future__ import annotations

import io
import json
import subprocess
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from owmm_logs import cdr, contract
from owmm_logs.check import check_log
from owmm_logs.digest import dumps
from owmm_logs.episode import EpisodeInfo
from owmm_logs.geometry import Intrinsics
from owmm_logs.reader import EpisodeReader
from owmm_logs.recover import recover
from owmm_logs.writer import EpisodeWriter
from tests.conftest import console_tool, run_owmm

RECORDS = {contract.EPISODE_TOPIC: contract.EPISODE_METADATA, contract.RESULT_TOPIC: contract.RESULT_METADATA}


def _metadata(log: Path) -> dict[str, dict[str, str]]:
    with open(log, "rb") as f:
        return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}


def test_the_writer_repeats_its_records_on_latched_topics(synthetic_log: Path) -> None:
    md = _metadata(synthetic_log)
    seen: dict[str, list[tuple[int, dict[str, str]]]] = {}
    with open(synthetic_log, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None
        qos = {ch.topic: ch.metadata["offered_qos_profiles"] for ch in summary.channels.values()}
        first_step_ns = None
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            if channel.topic == contract.STEP and first_step_ns is None:
                first_step_ns = json.loads(decoded.data)["start_ns"]
            if channel.topic in RECORDS:
                assert schema is not None and schema.name == "std_msgs/msg/String"
                seen.setdefault(channel.topic, []).append((message.log_time, json.loads(decoded.data)))
    for topic, name in RECORDS.items():
        assert "durability: 1" in qos[topic]          # transient local: late joiners get it
        assert [rec for _, rec in seen[topic]] == [md[name]]     # once, key for key the record
    assert first_step_ns is not None
    assert seen[contract.EPISODE_TOPIC][0][0] <= first_step_ns  # with the preamble, before step 0
    with EpisodeReader(synthetic_log) as r:
        assert seen[contract.RESULT_TOPIC][0][0] == r.step(-1).end_ns   # after the last step


def test_rosbags_anyreader_reads_the_record_topics(synthetic_log: Path) -> None:
    md = _metadata(synthetic_log)
    with AnyReader([synthetic_log], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        conns = [c for c in reader.connections if c.topic in RECORDS]
        assert {c.topic for c in conns} == set(RECORDS)
        assert all(c.msgtype == "std_msgs/msg/String" for c in conns)
        got = {conn.topic: json.loads(reader.deserialize(raw, conn.msgtype).data)  # type: ignore[attr-defined]  # rosbags types a message as object
               for conn, _t, raw in reader.messages(connections=conns)}
    assert got == {t: md[name] for t, name in RECORDS.items()}
    assert EpisodeInfo.from_metadata(got[contract.EPISODE_TOPIC]).episode_id == "synth-7"


def copy_mcap(src: Path, dst: Path, *, metadata: bool = True,
              edit: Callable[[str, bytes], bytes | None] | None = None,
              edit_metadata: Callable[[str, dict[str, str]], dict[str, str]] | None = None) -> Path:
    """Copy an MCAP log with the mcap library: without its metadata records (as ROS tools
    leave a log), or with messages (`edit` → None drops one) or records edited."""
    with open(src, "rb") as f, open(dst, "wb") as out:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        w = Writer(out)
        w.start(profile="ros2", library="test")
        schemas = {sid: w.register_schema(s.name, s.encoding, s.data) for sid, s in summary.schemas.items()}
        chans = {cid: w.register_channel(c.topic, c.message_encoding, schemas[c.schema_id], dict(c.metadata))
                 for cid, c in summary.channels.items()}
        if metadata:
            for m in reader.iter_metadata():
                md = dict(m.metadata)
                w.add_metadata(m.name, edit_metadata(m.name, md) if edit_metadata else md)
        for _s, channel, message in reader.iter_messages(log_time_order=False):
            data = message.data if edit is None else edit(channel.topic, message.data)
            if data is not None:
                w.add_message(chans[channel.id], message.log_time, data, message.publish_time)
        w.finish()
    return dst


def test_a_log_without_metadata_is_read_checked_and_shown_from_its_topics(synthetic_log: Path,
                                                                          tmp_path: Path) -> None:
    bare = copy_mcap(synthetic_log, tmp_path / "bare.mcap", metadata=False)
    assert _metadata(bare) == {}
    with EpisodeReader(synthetic_log) as a, EpisodeReader(bare) as b:
        assert b.record_sources == {contract.EPISODE_METADATA: "topic", contract.RESULT_METADATA: "topic"}
        assert b.episode == a.episode and b.result == a.result
        assert len(b) == len(a) and b.step(3).record == a.step(3).record     # steps from the records
    assert check_log(bare) == []
    p = run_owmm("info", str(bare))
    assert p.returncode == 0 and "synth-7" in p.stdout and "contract 1.1" in p.stdout
    assert "owmm.episode, owmm.result from their latched topics" in p.stdout

    # Neither records nor topics: not an episode (exit 2, one line).
    none = copy_mcap(synthetic_log, tmp_path / "none.mcap", metadata=False,
                     edit=lambda t, d: None if t in RECORDS else d)
    p = run_owmm("check", str(none))
    assert p.returncode == 2 and f"no {contract.EPISODE_TOPIC} topic" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def test_check_holds_1_1_logs_to_their_record_topics_and_accepts_1_0(synthetic_log: Path, tmp_path: Path) -> None:
    def other_task(topic: str, data: bytes) -> bytes:
        if topic != contract.EPISODE_TOPIC:
            return data
        msg = cdr.decode(data, "std_msgs/msg/String")
        assert msg is not None
        rec = json.loads(msg.data)
        return bytes(cdr.encode_string(dumps({**rec, "task": "Move y from the c to the d."})))

    differs = copy_mcap(synthetic_log, tmp_path / "differs.mcap", edit=other_task)
    assert [str(v) for v in check_log(differs)] == [
        f"[episode] {contract.EPISODE_TOPIC} differs from the owmm.episode metadata record (task)"]

    # A record topic that is not JSON, beside intact metadata: a violation (exit 1), not an unreadable log.
    garbled = copy_mcap(synthetic_log, tmp_path / "garbled.mcap",
                        edit=lambda t, d: bytes(cdr.encode_string("{oops")) if t == contract.RESULT_TOPIC else d)
    p = run_owmm("check", str(garbled))
    assert p.returncode == 1 and f"[json] {contract.RESULT_TOPIC} at " in p.stdout, p.stdout + p.stderr

    lacks = copy_mcap(synthetic_log, tmp_path / "lacks.mcap", edit=lambda t, d: None if t in RECORDS else d)
    found = [str(v) for v in check_log(lacks)]
    assert len(found) == 2 and all("[topic] required topic /owmm/" in v and "contract 1.1" in v for v in found)

    def version(v: str) -> Callable[[str, dict[str, str]], dict[str, str]]:
        return lambda name, md: {**md, "contract_version": v} if name == contract.EPISODE_METADATA else md

    old = copy_mcap(synthetic_log, tmp_path / "old.mcap", edit=lambda t, d: None if t in RECORDS else d,
                    edit_metadata=version("1.0"))
    assert check_log(old) == []                       # a 1.0 log needs no record topics
    future = copy_mcap(synthetic_log, tmp_path / "future.mcap", edit=lambda t, d: None if t in RECORDS else d,
                       edit_metadata=version("2.0"))
    assert any("contract version 2.0 is not one this version reads (1.0, 1.1)" in str(v)
               for v in check_log(future))


def _crashed_log(steps: int) -> bytes:
    """The bytes a writer killed after `steps` finished steps left (no result, no footer)."""
    info = EpisodeInfo(episode_id="crash", task="Move x from the a to the b.", scene="s", source="synthetic")
    buf = io.BytesIO()
    w = EpisodeWriter(buf, info)
    png = b"\x89PNG not decoded here"
    w.add_scene_frame(1, png, "png", np.eye(4), 5)
    for k in range(steps):
        with w.begin_step(100 * (k + 1)) as s:
            s.camera(100 * (k + 1), png, "png", np.zeros((2, 2), np.float32), Intrinsics.from_fov(2, 2, 90))
            s.end(100 * (k + 1) + 50)
    w.begin_step(10_000).camera(10_000, png, "png", None, Intrinsics.from_fov(2, 2, 90))   # in progress
    return buf.getvalue()


def test_a_crashed_log_recovers_with_one_episode_record_and_a_truncated_result(tmp_path: Path) -> None:
    crashed = tmp_path / "crashed.mcap"
    crashed.write_bytes(_crashed_log(3))
    out = tmp_path / "recovered.mcap"
    report = recover(crashed, out)
    assert report.steps_kept == 3 and report.lost_messages == {}     # the record topics are not "lost"
    with EpisodeReader(out) as r:
        assert r.result is not None and r.result["outcome"] == "truncated"
        assert [m.topic for m in r.iter_raw()].count(contract.EPISODE_TOPIC) == 1
        assert r.topic_record(contract.RESULT_METADATA) == r.metadata[contract.RESULT_METADATA]
        assert r.episode.episode_id == "crash"
    found = check_log(out)      # the tiny log lacks agent topics, but is an episode with a result
    assert found and {v.code for v in found} <= {"topic"} and not any("/owmm/episode" in str(v)
                                                                     or "/owmm/result" in str(v) for v in found)


def _rosbags_convert() -> str:
    return console_tool("rosbags-convert", "rosbags")


def test_recover_of_a_cut_rosbags_copy_finds_the_episode_on_its_topic(synthetic_log: Path, tmp_path: Path) -> None:
    copy = tmp_path / "copy"
    subprocess.run([_rosbags_convert(), "--src", str(synthetic_log), "--dst", str(copy), "--dst-storage", "mcap"],
                   check=True, capture_output=True, timeout=120)
    storage = next(copy.glob("*.mcap"))
    assert contract.EPISODE_METADATA not in _metadata(storage)
    with open(storage, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    last = max(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    cut = tmp_path / "cut.mcap"          # the copy's summary and footer are gone
    cut.write_bytes(storage.read_bytes()[: last.chunk_start_offset + last.chunk_length + 7])
    out = tmp_path / "out.mcap"
    report = recover(cut, out)
    with EpisodeReader(out) as r, EpisodeReader(synthetic_log) as a:
        assert report.steps_kept == len(a) and report.had_result     # the result rode on its topic
        assert r.episode == a.episode and r.record_sources[contract.EPISODE_METADATA] == "metadata"
        assert r.result is not None and a.result is not None and r.result["outcome"] == a.result["outcome"]


def test_only_the_writer_writes_the_record_topics(tmp_path: Path) -> None:
    from owmm_logs.errors import WriterError
    info = EpisodeInfo(episode_id="twice", task="Move x from the a to the b.", scene="s", source="synthetic")
    path = tmp_path / "twice.mcap"
    with EpisodeWriter(path, info) as w:
        with w.begin_step(100) as s:
            for topic in RECORDS:
                with pytest.raises(WriterError, match="written by the writer itself"):
                    s.write(topic, 100, dumps({"schema": "x"}))
            s.end(150)
        w.set_result("success")
    with EpisodeReader(path) as r:
        topics = [m.topic for m in r.iter_raw()]
        assert [topics.count(t) for t in RECORDS] == [1, 1]
        assert r.topic_record(contract.RESULT_METADATA) == r.metadata[contract.RESULT_METADATA]
