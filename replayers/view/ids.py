"""Deterministic identities for Rerun chunks: the recording id and every row and chunk id.

Rerun stamps each row and chunk with a TUID (a 64-bit wall-clock nanosecond time and a
64-bit counter) when it is logged, so two exports of one log would differ in every chunk.
`IdSource` hands out TUIDs from a per-recording base instead, in emission order, and
`IdSource.stamp` rewrites a chunk's ids with them. Rerun orders rows that share a time by
their row id, so ids increase in the order the exporter emits the rows, as the SDK's own
would.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pyarrow as pa
from rerun_bindings import ChunkInternal as Chunk

APPLICATION_ID = "owmm"
"""The Rerun application id of every owmm recording: one default blueprint per app."""

_ID_KEY = b"rerun:id"


def recording_id_for(episode_id: str, replay_model: str | None = None) -> str:
    """The Rerun recording id of an episode's view (and of its overlay with a replay).

    Derived from the episode id alone, so the same log always lands in the same recording,
    and a replay overlay (a different recording content) in a different one.
    """
    return episode_id if replay_model is None else f"{episode_id}+replay:{replay_model}"


def _digest64(text: str) -> int:
    return int.from_bytes(hashlib.sha256(text.encode("utf-8")).digest()[:8], "big")


class IdSource:
    """TUIDs ``(time, counter)`` with a fixed, recording-derived time part.

    The time part is the recording id's digest with the top bit cleared (a plausible,
    positive nanosecond value, never the wall clock); the counter starts at 1.
    """

    def __init__(self, recording_id: str) -> None:
        self.time = _digest64(recording_id) & 0x7FFF_FFFF_FFFF_FFFF
        self._next = 1

    def take(self, n: int) -> int:
        """Reserve `n` consecutive counters; returns the first."""
        first = self._next
        self._next += n
        return first

    def chunk_id(self, counter: int) -> str:
        """Rerun's text form of a chunk TUID: upper-case time, lower-case counter."""
        return f"chunk_{self.time:016X}{counter:016x}"

    def row_ids(self, first: int, n: int) -> pa.Array:
        """The row-id column for `n` rows numbered from counter `first`."""
        rows = np.empty((n, 2), dtype=">u8")
        rows[:, 0] = self.time
        rows[:, 1] = np.arange(first, first + n, dtype=np.uint64)
        return pa.FixedSizeBinaryArray.from_buffers(pa.binary(16), n, [None, pa.py_buffer(rows.tobytes())])

    def stamp(self, chunk: Chunk) -> Chunk:
        """The same chunk (one made by the SDK, e.g. from a URDF) with this source's next
        chunk id and row ids."""
        rb = chunk.to_record_batch()
        n = rb.num_rows
        first = self.take(n + 1)
        field = rb.schema.field(0)
        if not pa.types.is_fixed_size_binary(field.type) or field.type.byte_width != 16:
            raise RuntimeError(f"unexpected Rerun chunk layout: first column is {field.type}, not a row id")
        metadata = dict(rb.schema.metadata or {})
        metadata[_ID_KEY] = self.chunk_id(first).encode("ascii")
        batch = pa.RecordBatch.from_arrays([self.row_ids(first + 1, n), *rb.columns[1:]],
                                           schema=rb.schema.with_metadata(metadata))
        [out] = Chunk.from_record_batch(batch, "auto", [], None)
        return out
