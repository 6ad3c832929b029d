"""The steps of `owmm check` (owmm_logs/check.py), each on its own: the episode records, each
channel and its schema, the required topics, the allowed step gaps, the streaming pass over
the messages and the index record."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.records import Channel, Schema

from owmm_logs import contract, rosmsg
from owmm_logs.check import (
    _allowed_gaps,
    _check_channel,
    _check_episode_records,
    _check_index,
    _check_required_topics,
    _check_schema_definition,
    _Collector,
    _MessagePass,
)
from owmm_logs.digest import sha256_hex
from owmm_logs.episode import EpisodeInfo, RawMessage
from owmm_logs.geometry import Intrinsics
from owmm_logs.reader import EpisodeReader
from owmm_logs.writer import EpisodeWriter

STRING = "std_msgs/msg/String"
INFO = EpisodeInfo(episode_id="split", task="Move x from the a to the b.", scene="s", source="sim")
QOS = {"offered_qos_profiles": ""}


def _codes(v: _Collector) -> list[str]:
    return [str(x) for x in v.items]


def _schema(name: str = STRING, data: bytes | None = None, encoding: str = "ros2msg") -> Schema:
    definition = rosmsg.message_definition(name).encode() if data is None else data
    return Schema(id=1, data=definition, encoding=encoding, name=name)


def _string(text: str) -> bytes:
    return bytes(rosmsg.serialize(rosmsg.string(text), STRING))


def _record(index: int, start: int, end: int, **extra: object) -> bytes:
    rec = {"schema": contract.STEP_SCHEMA, "index": index, "start_ns": start, "end_ns": end, "model": "m",
           "latency_s": 0.0, "outcome": "ok", "ground_truth": {}, **extra}
    return _string(json.dumps(rec))


def _log(tmp_path: Path, info: EpisodeInfo = INFO, steps: int = 1, **extra: Any) -> Path:
    """A log of `steps` steps with camera messages only; with `extra`, a result that carries it."""
    path = tmp_path / f"{info.episode_id}-{steps}.mcap"
    png = b"\x89PNG fake"
    with EpisodeWriter(path, info) as w:
        for k in range(steps):
            with w.begin_step(100 * (k + 1)) as s:
                s.camera(100 * (k + 1), png, "png", np.zeros((2, 2), np.float32), Intrinsics.from_fov(2, 2, 90))
                s.end(100 * (k + 1) + 50)
        if extra:
            w.set_result("success", **extra)
    return path


# --- records, channels, topics ----------------------------------------------------------------
def test_episode_records_report_a_missing_result_but_not_a_finished_episode(tmp_path: Path) -> None:
    v = _Collector()
    with EpisodeReader(_log(tmp_path)) as r:
        _check_episode_records(v, r)
    assert _codes(v) == ["[result] no owmm.result metadata record (the episode did not finish)"]
    v = _Collector()
    with EpisodeReader(_log(tmp_path, steps=2, note="x")) as r:
        _check_episode_records(v, r)
    assert v.items == []


def test_a_conforming_channel_passes_and_each_fault_is_named() -> None:
    good = Channel(id=1, topic=contract.RESPONSE, message_encoding="cdr", metadata=QOS, schema_id=1)
    v = _Collector()
    _check_channel(v, good, _schema())
    assert v.items == []
    _check_channel(v, good, None)
    bad = Channel(id=2, topic=contract.RESPONSE, message_encoding="json", metadata={}, schema_id=1)
    _check_channel(v, bad, _schema("std_msgs/msg/Header", encoding="jsonschema"))
    text = "\n".join(_codes(v))
    assert f"[channel] {contract.RESPONSE}: no schema" in text
    assert "message encoding 'json', expected 'cdr'" in text and "schema encoding 'jsonschema'" in text
    assert "type std_msgs/msg/Header, the contract says std_msgs/msg/String" in text
    assert "no offered_qos_profiles" in text


def test_schema_definition_needs_every_section_and_a_parsable_text() -> None:
    v = _Collector()
    _check_schema_definition(v, "/t", _schema("sensor_msgs/msg/Image", b"std_msgs/Header header\nuint32 height\n"))
    assert len(v.items) == 1 and "is not a complete ros2msg definition (no section for" in str(v.items[0])
    v = _Collector()
    _check_schema_definition(v, "/t", _schema("my_pkg/msg/Foo", b"this is not ! a definition\n"))
    assert len(v.items) == 1 and "is not a valid ros2msg definition" in str(v.items[0])
    assert len(v.items[0].message) <= 200
    v = _Collector()
    _check_schema_definition(v, "/t", _schema("sensor_msgs/msg/CompressedImage"))
    assert v.items == []


def test_required_topics_are_reported_and_agent_topics_detected(tmp_path: Path) -> None:
    v = _Collector()
    with EpisodeReader(_log(tmp_path)) as r:
        assert _check_required_topics(v, r) is False
    missing = {str(x).split("required topic ")[1].split(" ")[0] for x in v.items}
    assert contract.TF in missing and contract.REQUEST in missing and contract.RGB not in missing


def test_allowed_gaps_come_from_the_result_and_replay_layers_allow_any(tmp_path: Path) -> None:
    with EpisodeReader(_log(tmp_path)) as r:
        assert _allowed_gaps(r) == set()
    with EpisodeReader(_log(tmp_path, steps=2, missing_steps=[3, 5])) as r:
        assert _allowed_gaps(r) == {3, 5}
    replay = EpisodeInfo(episode_id="rep", task="t", scene="s", source="replay")
    with EpisodeReader(_log(tmp_path, replay, missing_steps=[1])) as r:
        assert _allowed_gaps(r) is None


# --- the message pass -------------------------------------------------------------------------
def _pass(need: tuple[str, ...] = (), gaps: set[int] | None = None) -> tuple[_Collector, _MessagePass]:
    v = _Collector()
    return v, _MessagePass(v, need, set() if gaps is None else gaps)


def test_log_times_and_stamps_may_not_go_back_per_topic() -> None:
    def info(stamp: int) -> bytes:
        k = Intrinsics.from_fov(2, 2, 90)
        return bytes(rosmsg.serialize(rosmsg.camera_info(stamp, "f", k), contract.TOPICS[contract.CAMERA_INFO].type))
    v, mp = _pass()
    mp.feed(RawMessage(contract.CAMERA_INFO, 10, info(10)))
    mp.feed(RawMessage(contract.RESPONSE, 5, _string("a")))        # another topic: its own clock
    mp.feed(RawMessage(contract.CAMERA_INFO, 9, info(8)))
    assert _codes(v) == [f"[time] {contract.CAMERA_INFO}: log time goes back at 9 ns",
                         f"[time] {contract.CAMERA_INFO}: header.stamp goes back at 8 ns"]


def test_a_message_that_does_not_decode_is_reported_and_skipped() -> None:
    v, mp = _pass()
    mp.feed(RawMessage(contract.RESPONSE, 5, b"\x00\x01"))
    mp.feed(RawMessage("/foreign", 6, b"\x00"))                    # decoded later with its own schema
    assert len(v.items) == 1 and str(v.items[0]).startswith(f"[decode] {contract.RESPONSE} at 5 ns does not decode as")
    assert mp.pending_in_step == 0


def test_json_topics_must_carry_an_object_of_their_schema() -> None:
    v, mp = _pass()
    mp.feed(RawMessage(contract.ACTION, 1, _string("not json")))
    mp.feed(RawMessage(contract.ACTION, 2, _string(json.dumps([1]))))
    mp.feed(RawMessage(contract.ACTION, 3, _string(json.dumps({"schema": contract.ACTION_SCHEMA}))))
    assert _codes(v) == [f"[json] {contract.ACTION} at 1 ns is not JSON",
                         f"[json] {contract.ACTION} at 2 ns: schema is not {contract.ACTION_SCHEMA!r}"]
    assert mp.step_topics == {contract.ACTION} and mp.pending_in_step == 1


def test_a_step_record_checks_the_step_and_starts_the_next() -> None:
    v, mp = _pass(need=(contract.RESPONSE, contract.ACTION))
    mp.feed(RawMessage(contract.RESPONSE, 10, _string("a")))
    mp.feed(RawMessage(contract.STEP, 20, _record(0, 10, 20)))
    assert _codes(v) == [f"[step] step 0: no {contract.ACTION} message"]
    assert (mp.expected_index, mp.prev_end, mp.ranges) == (1, 20, [(10, 20)])
    assert mp.step_topics == set() and mp.pending_in_step == 0
    mp.feed(RawMessage(contract.RESPONSE, 15, _string("late")))    # inside the ended step
    assert str(v.items[-1]) == f"[step] {contract.RESPONSE} at 15 ns lies inside an ended step"
    mp.finish()
    assert str(v.items[-1]) == "[step] 1 message(s) after the last step record belong to no complete step"


def test_requests_are_checked_against_the_images_logged_in_their_step() -> None:
    v, mp = _pass()
    png = b"\x89PNG fake"
    rgb = bytes(rosmsg.serialize(rosmsg.compressed_image(10, "f", "png", png), contract.TOPICS[contract.RGB].type))
    mp.feed(RawMessage(contract.RGB, 10, rgb))
    assert mp.image_digests == {(contract.RGB, 10): sha256_hex(png)}
    request = {"schema": contract.REQUEST_SCHEMA, "input_fingerprint": "a" * 64, "request_key": "b" * 64,
               "images": [{"topic": contract.RGB, "stamp_ns": 10, "sha256": sha256_hex(png)},
                          {"topic": contract.RGB, "stamp_ns": 11, "sha256": sha256_hex(png)}]}
    mp.feed(RawMessage(contract.REQUEST, 10, _string(json.dumps(request))))
    assert v.items == [] and len(mp.step_requests) == 1            # checked when the step closes
    mp.feed(RawMessage(contract.STEP, 20, _record(0, 10, 20)))
    assert _codes(v) == [f"[digest] step 0: request image 2 refers to {contract.RGB} at 11 ns, which is not in the log"]
    assert mp.step_requests == []


def test_a_step_gap_is_reported_unless_allowed() -> None:
    v, mp = _pass(gaps={1})
    mp.feed(RawMessage(contract.STEP, 20, _record(0, 10, 20)))
    mp.feed(RawMessage(contract.STEP, 40, _record(2, 30, 40)))      # step 1 allowed missing
    assert v.items == []
    v, mp = _pass()
    mp.feed(RawMessage(contract.STEP, 20, _record(0, 10, 20)))
    mp.feed(RawMessage(contract.STEP, 40, _record(2, 30, 40)))
    assert _codes(v) == ["[step] step record index 2: steps 1…1 are missing"]
    v, mp = _pass(gaps=None)
    mp.allowed_gaps = None                                          # a replay layer: any gap
    mp.feed(RawMessage(contract.STEP, 40, _record(7, 30, 40)))
    assert v.items == [] and mp.expected_index == 8


# --- the index record -------------------------------------------------------------------------
def test_the_index_must_list_the_step_ranges(tmp_path: Path) -> None:
    with EpisodeReader(_log(tmp_path, steps=2)) as r:
        v = _Collector()
        _check_index(v, r, [(100, 150), (200, 250)])
        assert v.items == []
        _check_index(v, r, [(100, 150)])
        assert _codes(v) == ["[index] owmm.index lists 2 step ranges that do not match the 1 step records"]


@pytest.mark.parametrize("steps", ["garbage", json.dumps([["x", 1]])])
def test_an_unreadable_index_is_reported_as_unknown(tmp_path: Path, steps: str) -> None:
    with EpisodeReader(_log(tmp_path)) as r:
        r.metadata[contract.INDEX_METADATA] = {"steps": steps}
        v = _Collector()
        _check_index(v, r, [(100, 150)])
    assert _codes(v) == ["[index] owmm.index lists ? step ranges that do not match the 1 step records"]
