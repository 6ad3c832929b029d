"""The steps of `owmm recover` (owmm_logs/recover.py), each on its own: the magic and profile
checks, the streamed prefix, the read past damage through the index, the filing of records
into complete steps, and the writing of what was salvaged."""

from __future__ import annotations

import io
import json
from collections.abc import Callable
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, ChunkIndex, Message, Schema

from owmm_logs import contract, rosmsg
from owmm_logs.episode import EpisodeInfo
from owmm_logs.errors import CorruptLogError, NotAnMcapError, NotRos2ProfileError
from owmm_logs.reader import MAGIC, EpisodeReader
from owmm_logs.recover import (
    _check_magic,
    _check_profile,
    _copy_preamble,
    _copy_units,
    _episode_info,
    _preamble_lost,
    _Prefix,
    _read_past_damage,
    _Salvage,
    _stream_prefix,
    _take_chunk,
    _Unit,
    _write_recovered,
    _write_result,
    _Written,
)
from owmm_logs.writer import EpisodeWriter
from recorders.synthetic import SyntheticSpec, write_synthetic_episode

STRING = "std_msgs/msg/String"
INFO = EpisodeInfo(episode_id="split", task="Move x from the a to the b.", scene="s", source="synthetic")


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("split_recover") / "ep.mcap"
    return write_synthetic_episode(path, SyntheticSpec(episode_id="split-3", seed=3, steps=4, width=32, height=32))


def _chunks(path: Path) -> list[ChunkIndex]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)


def _flipped(log: Path, tmp_path: Path, k: int) -> Path:
    """A copy of `log` with one byte flipped in the middle of chunk `k` (k = 0: the preamble)."""
    data = bytearray(log.read_bytes())
    c = _chunks(log)[k]
    data[c.chunk_start_offset + c.chunk_length // 2] ^= 0xFF
    out = tmp_path / f"flipped{k}.mcap"
    out.write_bytes(bytes(data))
    return out


def _stream(path: Path) -> tuple[_Salvage, _Prefix]:
    salvage = _Salvage()
    with open(path, "rb") as f:
        prefix = _stream_prefix(f, path, path.stat().st_size, salvage)
    return salvage, prefix


def _string(text: str) -> bytes:
    return bytes(rosmsg.serialize(rosmsg.string(text), STRING))


def _step(index: int, start: int, end: int) -> bytes:
    return _string(json.dumps({"schema": contract.STEP_SCHEMA, "index": index, "start_ns": start, "end_ns": end}))


def _salvage_with_channels() -> _Salvage:
    """A salvage that knows channel 1 (the RGB topic), 2 (step records), 3 (scene frames)."""
    s = _Salvage()
    s.take(Schema(id=1, data=b"", encoding="ros2msg", name=STRING))
    for cid, topic in ((1, contract.RGB), (2, contract.STEP), (3, contract.SCENE_IMAGES)):
        s.take(Channel(id=cid, topic=topic, message_encoding="cdr", metadata={}, schema_id=1))
    return s


def _msg(cid: int, t: int, data: bytes = b"x") -> Message:
    return Message(channel_id=cid, log_time=t, data=data, publish_time=t, sequence=0)


# --- the magic and the profile ---------------------------------------------------------------
@pytest.mark.parametrize(("head", "why"), [(b"", "empty file"), (MAGIC[:4], "truncated inside the MCAP magic"),
                                           (b"GARBAGE!!!", "bad magic bytes")])
def test_check_magic_says_why_a_file_is_not_an_mcap(head: bytes, why: str) -> None:
    with pytest.raises(NotAnMcapError, match=why):
        _check_magic(io.BytesIO(head), Path("x.mcap"), len(head))


def test_check_magic_accepts_the_magic_and_reads_only_it() -> None:
    f = io.BytesIO(MAGIC + b"rest")
    _check_magic(f, Path("x.mcap"), len(MAGIC) + 4)
    assert f.tell() == len(MAGIC)


def test_check_profile_refuses_only_another_profile() -> None:
    _check_profile(Path("x.mcap"), None)                 # not a header: nothing to say
    _check_profile(Path("x.mcap"), contract.PROFILE)
    with pytest.raises(NotRos2ProfileError, match="'ros1'"):
        _check_profile(Path("x.mcap"), "ros1")


# --- the streamed prefix ---------------------------------------------------------------------
def test_stream_prefix_of_a_whole_file_reads_to_the_footer(log: Path) -> None:
    salvage, prefix = _stream(log)
    assert prefix.had_footer and prefix.readable == log.stat().st_size
    assert prefix.stop_reason == "end of file" and not prefix.damaged and not prefix.index_may_help
    assert [rec["index"] for _, rec in salvage.units if rec] == [0, 1, 2, 3]
    assert contract.EPISODE_METADATA in salvage.metadata and not salvage.current


def test_stream_prefix_stops_at_a_damaged_chunk_with_the_good_prefix(log: Path, tmp_path: Path) -> None:
    bad = _flipped(log, tmp_path, 2)                     # step 1's chunk
    salvage, prefix = _stream(bad)
    chunk = _chunks(log)[2]
    assert prefix.damaged and prefix.stop_reason.startswith("damaged chunk (")
    assert prefix.readable == chunk.chunk_start_offset   # everything before the chunk read
    assert [rec["index"] for _, rec in salvage.units if rec] == [0]
    assert salvage.damaged_ranges == [(chunk.message_start_time, chunk.message_end_time)]
    assert prefix.index_may_help


def test_stream_prefix_of_a_cut_file_names_the_cut(log: Path, tmp_path: Path) -> None:
    chunk = _chunks(log)[3]
    cut_at = chunk.chunk_start_offset + chunk.chunk_length // 2
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(log.read_bytes()[:cut_at])
    salvage, prefix = _stream(cut)
    assert prefix.stop_reason == f"file ends inside a record at byte {cut_at}"
    assert prefix.readable == chunk.chunk_start_offset and not prefix.had_footer and not prefix.damaged
    assert len(salvage.units) == 2


def test_take_chunk_files_its_records_or_reports_the_damage(log: Path, tmp_path: Path) -> None:
    def first_chunk(path: Path) -> Chunk:
        from mcap.stream_reader import StreamReader
        with open(path, "rb") as f:
            return next(r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk))
    good, prefix = _Salvage(), _Prefix(8)
    assert _take_chunk(first_chunk(log), good, prefix) and good.channels and prefix.stop_reason == "end of file"
    bad, prefix = _Salvage(), _Prefix(8)
    assert not _take_chunk(first_chunk(_flipped(log, tmp_path, 0)), bad, prefix)
    assert prefix.damaged and "damaged chunk" in prefix.stop_reason and not bad.channels
    assert len(bad.damaged_ranges) == 1


# --- reading past damage through the index ----------------------------------------------------
def test_read_past_damage_skips_only_the_damaged_chunk(log: Path, tmp_path: Path) -> None:
    bad = _flipped(log, tmp_path, 2)
    salvage = _Salvage()
    size = bad.stat().st_size
    with open(bad, "rb") as f:
        prefix = _stream_prefix(f, bad, size, salvage)
        assert _read_past_damage(f, size, salvage, prefix) == 1
    assert prefix.readable == size - _chunks(log)[2].chunk_length
    assert prefix.stop_reason == "1 damaged chunk(s) skipped through the index"
    assert [rec["index"] for _, rec in salvage.units if rec] == [0, 2, 3]
    assert contract.INDEX_METADATA in salvage.metadata      # from the summary


def test_read_past_damage_without_an_index_keeps_the_prefix(log: Path, tmp_path: Path) -> None:
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(_flipped(log, tmp_path, 2).read_bytes()[: _chunks(log)[3].chunk_start_offset])
    salvage = _Salvage()
    size = cut.stat().st_size
    with open(cut, "rb") as f:
        prefix = _stream_prefix(f, cut, size, salvage)
        readable, reason = prefix.readable, prefix.stop_reason
        assert _read_past_damage(f, size, salvage, prefix) == 1     # the damaged chunk of the prefix
    assert (prefix.readable, prefix.stop_reason) == (readable, reason)
    prefix.damaged = False
    with open(cut, "rb") as f:
        assert _read_past_damage(f, size, salvage, prefix) == 0


# --- filing records into steps ----------------------------------------------------------------
def test_a_step_record_closes_the_step_with_the_messages_inside_its_range() -> None:
    s = _salvage_with_channels()
    for t in (5, 10, 15):
        s.take(_msg(1, t))
    s.take(_msg(2, 20, _step(0, 10, 20)))
    (msgs, record), = s.units
    assert [m[1] for m in msgs] == [10, 15, 20] and record is not None and record["index"] == 0
    assert s.lost == {contract.RGB: 1} and s.current == []       # the message at 5 had no step


def test_a_step_touching_damage_is_dropped_and_its_index_noted() -> None:
    s = _salvage_with_channels()
    s.damaged_ranges.append((12, 13))
    s.take(_msg(3, 1))                                           # a scene frame (preamble)
    s.take(_msg(1, 11))
    s.take(_msg(2, 20, _step(4, 10, 20)))
    assert s.units == [] and s.missing_steps == [4]
    assert s.lost == {contract.RGB: 1, contract.STEP: 1}
    assert [m[0] for m in s.current] == [contract.SCENE_IMAGES]  # kept for the first complete step
    s.take(_msg(2, 40, _step(5, 30, 40)))                        # a clean step: keeps the preamble
    (msgs, _), = s.units
    assert [m[0] for m in msgs] == [contract.SCENE_IMAGES, contract.STEP]


def test_once_a_step_is_complete_a_dropped_step_loses_everything_it_had() -> None:
    s = _salvage_with_channels()
    s.take(_msg(2, 20, _step(0, 10, 20)))
    s.take(_msg(3, 25))
    s.take(_msg(2, 30, _string("not json")))                     # a malformed record
    assert len(s.units) == 1 and s.missing_steps == [] and s.current == []
    assert s.lost == {contract.SCENE_IMAGES: 1, contract.STEP: 1}


def test_messages_of_unknown_channels_are_ignored_and_record_topics_fill_gaps_only() -> None:
    s = _salvage_with_channels()
    s.take(_msg(99, 5))
    assert s.current == []
    s.take(Channel(id=4, topic=contract.EPISODE_TOPIC, message_encoding="cdr", metadata={}, schema_id=1))
    s.take(Channel(id=5, topic=contract.RESULT_TOPIC, message_encoding="cdr", metadata={}, schema_id=1))
    s.take(_msg(4, 1, _string(json.dumps({"episode_id": "from-topic"}))))
    s.take(_msg(5, 2, _string(json.dumps({"outcome": "success"}))))
    assert s.current == [] and set(s.topic_records) == {contract.EPISODE_METADATA, contract.RESULT_METADATA}
    s.metadata[contract.EPISODE_METADATA] = {"episode_id": "from-metadata"}
    s.adopt_topic_records()
    assert s.metadata[contract.EPISODE_METADATA] == {"episode_id": "from-metadata"}
    assert s.metadata[contract.RESULT_METADATA] == {"outcome": "success"}


# --- the episode and what is written ----------------------------------------------------------
def test_episode_info_says_why_there_is_none() -> None:
    with pytest.raises(CorruptLogError, match="not an owmm episode log"):
        _episode_info(Path("x.mcap"), {}, undamaged=True)
    with pytest.raises(CorruptLogError, match="before the damage"):
        _episode_info(Path("x.mcap"), {}, undamaged=False)
    with pytest.raises(CorruptLogError, match="malformed owmm.episode metadata"):
        _episode_info(Path("x.mcap"), {contract.EPISODE_METADATA: {"schema": "x"}}, undamaged=True)
    info = _episode_info(Path("x.mcap"), {contract.EPISODE_METADATA: INFO.to_metadata()}, undamaged=True)
    assert info.episode_id == "split"


def _written_log(tmp_path: Path, body: Callable[[EpisodeWriter], object]) -> EpisodeReader:
    """The log `body` writes (the episode's messages), opened."""
    path = tmp_path / "w.mcap"
    with EpisodeWriter(path, INFO) as w:
        body(w)
    return EpisodeReader(path)


def test_copy_preamble_copies_only_the_latched_topics(tmp_path: Path) -> None:
    written = _Written()
    msgs = [(contract.SCENE_IMAGES, 1, b"a"), (contract.RGB, 2, b"b")]
    rest: list = []

    def body(w: EpisodeWriter) -> None:
        rest.extend(_copy_preamble(w, msgs, written))
    with _written_log(tmp_path, body) as r:
        topics = [m.topic for m in r.iter_raw()]
    assert rest == [(contract.RGB, 2, b"b")]
    assert written.messages == 1 and written.preamble == {contract.SCENE_IMAGES} and written.steps == 0
    assert contract.SCENE_IMAGES in topics and contract.RGB not in topics


def test_copy_units_writes_each_step_in_its_range(tmp_path: Path) -> None:
    written = _Written()
    urdf = (contract.ROBOT_DESCRIPTION, 1, _string("<robot/>"))
    units: list[_Unit] = [([urdf, (contract.STEP, 20, _step(0, 10, 20))], {"start_ns": 10, "end_ns": 20}),
             ([(contract.STEP, 40, _step(1, 30, 40))], {"start_ns": 30, "end_ns": 40})]
    with _written_log(tmp_path, lambda w: _copy_units(w, units, written)) as r:
        assert [s.index for s in r] == [0, 1]
        assert [m.topic for m in r.iter_raw()].count(contract.ROBOT_DESCRIPTION) == 1
    assert written.steps == 2 and written.messages == 3 and written.preamble == {contract.ROBOT_DESCRIPTION}


def test_write_result_keeps_the_source_result_and_adds_the_gaps(tmp_path: Path) -> None:
    res = {"outcome": "success", "reason": "done", "metrics": json.dumps({"spl": 0.5}), "extra": json.dumps({"k": 1})}
    with _written_log(tmp_path, lambda w: _write_result(w, res, 3, 0, [2])) as r:
        assert r.result is not None and r.result["outcome"] == "success" and r.result["reason"] == "done"
        assert r.result["metrics"] == {"spl": 0.5} and r.result["extra"] == {"k": 1, "missing_steps": [2]}
    with _written_log(tmp_path, lambda w: _write_result(w, None, 3, 7, [])) as r:
        assert r.result is not None and r.result["outcome"] == "truncated"
        assert "recovered 3 complete step(s)" in r.result["reason"] and "7 message(s)" in r.result["reason"]
        assert "missing_steps" not in (r.result["extra"] or {})


def test_write_recovered_keeps_a_lone_preamble_and_counts_the_rest_lost(tmp_path: Path) -> None:
    s = _salvage_with_channels()
    s.metadata[contract.EPISODE_METADATA] = INFO.to_metadata()
    s.current = [(contract.SCENE_IMAGES, 1, b"a"), (contract.RGB, 2, b"b")]
    written, missing = _write_recovered(tmp_path / "out.mcap", INFO, s, 0)
    assert written.preamble == {contract.SCENE_IMAGES} and written.steps == 0 and missing == []
    assert s.lost == {contract.RGB: 1}
    with EpisodeReader(tmp_path / "out.mcap") as r:
        assert r.result is not None and r.result["outcome"] == "truncated"


def test_preamble_lost_lists_the_required_latched_topics_not_kept() -> None:
    scene_topics = sorted([contract.SCENE_IMAGES, contract.SCENE_POSES])
    info = EpisodeInfo(episode_id="e", task="t", scene="s", source="rosbag")
    assert _preamble_lost(info, _salvage_with_channels(), set()) == []   # a robot log without agent topics
    with_channel = _salvage_with_channels()
    with_channel.take(Channel(id=6, topic=contract.REQUEST, message_encoding="cdr", metadata={}, schema_id=1))
    assert _preamble_lost(info, with_channel, set()) == scene_topics
    assert _preamble_lost(info, with_channel, set(scene_topics)) == []
    with_message = _salvage_with_channels()
    with_message.units.append(([(contract.REQUEST, 1, b"")], None))
    assert _preamble_lost(info, with_message, {contract.SCENE_POSES}) == [contract.SCENE_IMAGES]
