"""Chunk records read in place give what mcap's own `breakup_chunk` gives."""

from __future__ import annotations

import io
from dataclasses import replace

import pytest
from mcap.records import Chunk, Message
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from owmm_logs.mcap_chunks import chunk_messages


def _chunks(compression: CompressionType) -> list[Chunk]:
    buf = io.BytesIO()
    w = Writer(buf, chunk_size=700, compression=compression)
    w.start(profile="ros2", library="test")
    sid = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
    chans = [w.register_channel(f"/t{i}", "cdr", sid) for i in range(3)]
    for k in range(60):
        w.add_message(chans[k % 3], log_time=1000 + k, publish_time=2000 + k, sequence=k,
                      data=bytes([k % 251]) * (k * 7 % 90))
    w.finish()
    return [r for r in StreamReader(io.BytesIO(buf.getvalue()), emit_chunks=True).records if isinstance(r, Chunk)]


@pytest.mark.parametrize("compression", [CompressionType.ZSTD, CompressionType.LZ4, CompressionType.NONE])
def test_same_messages_as_mcap(compression: CompressionType) -> None:
    chunks = _chunks(compression)
    assert len(chunks) > 3
    for chunk in chunks:
        theirs = [(m.channel_id, m.sequence, m.log_time, m.publish_time, m.data)
                  for m in breakup_chunk(chunk, validate_crc=True) if isinstance(m, Message)]
        assert [(*m[:4], bytes(m.data)) for m in chunk_messages(chunk, validate_crc=True)] == theirs


def test_damage_is_an_error() -> None:
    chunk = _chunks(CompressionType.NONE)[1]
    with pytest.raises(CRCValidationError):
        list(chunk_messages(replace(chunk, data=chunk.data[:-1] + b"\xff"), validate_crc=True))
    with pytest.raises(ValueError):
        list(chunk_messages(replace(chunk, data=chunk.data[:-5], uncompressed_crc=0)))
