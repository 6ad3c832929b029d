"""The message records of one MCAP chunk, read straight out of its decompressed bytes.

mcap's `breakup_chunk` parses every record through a file-like stream, several small reads
per message; on a log of a few thousand messages that costs more than decompressing the
chunks. Here a chunk is decompressed once (zstd, lz4 or none, with the CRC checked when
asked, as mcap does) and its Message records (opcode 0x05: channel id u16, sequence u32,
log time u64, publish time u64, data) are unpacked in place; other records inside a chunk
(schemas, channels) are skipped, since the reader takes those from the summary. A
message's data is a view into the decompressed chunk, not a copy: a 512² episode carries
over a megabyte of image bytes per step, and most readers pass them on or decode them.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator
from typing import NamedTuple

from mcap.exceptions import UnsupportedCompressionError
from mcap.records import Chunk
from mcap.stream_reader import CRCValidationError

try:
    import zstandard
except ImportError:  # pragma: no cover - mcap's own optional dependency
    zstandard = None  # type: ignore[assignment]  # None marks it missing; checked before each use
try:
    import lz4.frame as lz4  # type: ignore[import-untyped]  # lz4 ships no type information (no stubs, no py.typed)
except ImportError:  # pragma: no cover - mcap's own optional dependency
    lz4 = None

MESSAGE = 0x05
_RECORD = struct.Struct("<BQ")          # opcode, body length
_MESSAGE = struct.Struct("<HIQQ")       # channel id, sequence, log time, publish time


class ChunkMessage(NamedTuple):
    """A Message record (the fields of ``mcap.records.Message``)."""
    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: memoryview              # a view into the chunk's bytes


def chunk_bytes(chunk: Chunk, validate_crc: bool = False) -> bytes:
    """The chunk's records, decompressed; CRCValidationError if asked to check and it fails.

    The same steps as mcap's `get_chunk_data_stream`, which hands the bytes back wrapped in
    a stream: reading them out of it again would copy every chunk once more.
    """
    if chunk.compression == "zstd":
        if zstandard is None:
            raise UnsupportedCompressionError("zstandard")
        data = zstandard.decompress(chunk.data, chunk.uncompressed_size)
    elif chunk.compression == "lz4":
        if lz4 is None:
            raise UnsupportedCompressionError("lz4")
        data = lz4.decompress(chunk.data)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise UnsupportedCompressionError(chunk.compression)
    if validate_crc and chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc:
        raise CRCValidationError(expected=chunk.uncompressed_crc, actual=zlib.crc32(data), record=chunk)
    return data


def chunk_messages(chunk: Chunk, validate_crc: bool = False) -> Iterator[ChunkMessage]:
    """The chunk's Message records in order. Raises ValueError on a record that runs past
    the chunk (a damaged chunk)."""
    data = chunk_bytes(chunk, validate_crc)
    view = memoryview(data)
    end = len(data)
    pos = 0
    head, msg = _RECORD.size, _MESSAGE.size
    while pos < end:
        if pos + head > end:
            raise ValueError("truncated record header in chunk")
        opcode, length = _RECORD.unpack_from(data, pos)
        body = pos + head
        pos = body + length
        if pos > end:
            raise ValueError("record runs past the end of its chunk")
        if opcode == MESSAGE:
            if length < msg:
                raise ValueError("message record too short")
            channel_id, sequence, log_time, publish_time = _MESSAGE.unpack_from(data, body)
            yield ChunkMessage(channel_id, sequence, log_time, publish_time, view[body + msg:pos])
