"""Columnar chunk building: rows collected per entity, sent as one chunk per batch of steps.

A `Series` gathers the rows of one entity — an index on the `step` and `sim_time`
timelines and, per row, any number of instances of an archetype's fields — and turns
them into one chunk. A chunk is an Arrow record batch in Rerun's chunk layout (a row-id
column, the index columns, one list column per component, described by ``rerun:*``
metadata); `ChunkFactory` builds it with pyarrow (`components`) and gives it deterministic
row and chunk ids (`ids.IdSource`) where the SDK would stamp wall-clock ones, then hands
it to the SDK's native layer as a `Chunk` (``rerun_bindings.ChunkInternal``).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import pyarrow as pa
import rerun_bindings as bindings

from replayers.view.components import Column, Instances, component, offsets
from replayers.view.ids import IdSource

Chunk = bindings.ChunkInternal
"""One Rerun chunk, as the SDK's native layer holds it."""

STEP = "step"
SIM_TIME = "sim_time"
_TIMESTAMP_FROM_NS = 10 * 365 * 24 * 3600 * 1_000_000_000   # stamps past ~1980: wall-clock epoch time

CHUNK_BYTES = 4 * 1024 * 1024
"""An entity holding this many image bytes is sent without waiting for the batch: Rerun
encodes a few-megabyte chunk markedly faster per byte than a hundred-megabyte one."""
BLOB_FIELDS = ("blob", "buffer")
"""Fields holding encoded bytes (EncodedImage.blob, DepthImage.buffer), counted against
`CHUNK_BYTES`."""

_ROW_ID = pa.field("rerun.controls.RowId", pa.binary(16), nullable=False, metadata={
    "rerun:kind": "control", "ARROW:extension:name": "rerun.datatypes.TUID",
    "ARROW:extension:metadata": '{"namespace":"row"}'})

Values = Sequence[tuple[Column, Sequence[Any]]]
"""A row's components: (column, its instance values) pairs."""


def _index(name: str, values: pa.Array) -> tuple[pa.Field, pa.Array]:
    return pa.field(name, values.type, metadata={"rerun:kind": "index", "rerun:index_name": name}), values


def _lists(flat: pa.Array, lengths: Sequence[int]) -> pa.Array:
    """`flat` cut into consecutive per-row lists of `lengths`."""
    return pa.ListArray.from_arrays(offsets(lengths), flat)


class ChunkFactory:
    """Makes every chunk of one recording, with deterministic ids and the time columns.

    `sim_time` is a duration timeline for simulator time (nanoseconds from the sim's
    zero) and a timestamp timeline for logs stamped in epoch time (converted rosbags), so
    the viewer shows "12.3 s" for one and a date for the other.
    """

    def __init__(self, ids: IdSource, first_stamp_ns: int) -> None:
        self.ids = ids
        self.epoch_time = first_stamp_ns >= _TIMESTAMP_FROM_NS

    def sim_time(self, times_ns: Sequence[int]) -> tuple[pa.Field, pa.Array]:
        arr = np.asarray(times_ns, dtype=np.int64).astype("datetime64[ns]" if self.epoch_time else "timedelta64[ns]")
        return _index(SIM_TIME, pa.array(arr))

    def chunk(self, path: str, indexes: Sequence[tuple[pa.Field, pa.Array]],
              columns: Iterable[tuple[Column, pa.Array]], rows: int) -> Chunk:
        """A chunk of `rows` rows from its index columns and its component list columns."""
        first = self.ids.take(rows + 1)
        fields, arrays = [_ROW_ID], [self.ids.row_ids(first + 1, rows)]
        for f, a in sorted(indexes, key=lambda fa: fa[0].name):
            fields.append(f)
            arrays.append(a)
        for col, a in sorted(columns, key=lambda ca: ca[0].name):
            fields.append(pa.field(col.name, a.type, metadata=col.metadata()))
            arrays.append(a)
        schema = pa.schema(fields, metadata={"rerun:entity_path": path, "rerun:id": self.ids.chunk_id(first)})
        [out] = Chunk.from_record_batch(pa.RecordBatch.from_arrays(arrays, schema=schema), "auto", [], None)
        return out

    def temporal(self, path: str, steps: Sequence[int] | None, times_ns: Sequence[int],
                 columns: Iterable[tuple[Column, pa.Array]]) -> Chunk:
        indexes = [self.sim_time(times_ns)]
        if steps is not None:
            indexes.append(_index(STEP, pa.array(np.asarray(steps, dtype=np.int64))))
        return self.chunk(path, indexes, columns, len(times_ns))

    def static(self, path: str, *rows: Instances | Values) -> Chunk:
        """One static row of archetypes (or of (column, values) pairs)."""
        return self.chunk(path, [], _one_row(rows), 1)

    def at(self, path: str, timeline: str, sequence: int, *rows: Instances | Values) -> Chunk:
        """One row of archetypes at `sequence` on a single sequence timeline."""
        return self.chunk(path, [_index(timeline, pa.array([sequence], pa.int64()))], _one_row(rows), 1)


def _one_row(rows: Iterable[Instances | Values]) -> list[tuple[Column, pa.Array]]:
    out = []
    for row in rows:
        for col, values in (row.columns() if isinstance(row, Instances) else row):
            out.append((col, _lists(col.encode(values), [len(values)])))
    return out


def archetype_columns(archetype: str, fields: Mapping[str, Sequence[Any]],
                      lengths: Sequence[int]) -> list[tuple[Column, pa.Array]]:
    """The list columns of `archetype` rows holding `lengths` instances each, from every
    field's instance values (what the SDK's ``Archetype.columns(...).partition(lengths)`` gives)."""
    out = []
    for name, values in fields.items():
        col = component(archetype, name)
        out.append((col, _lists(col.encode(values), lengths)))
    return out


class Series:
    """The rows of one entity for one archetype, in the order they are added.

    Each row holds `n` instances: every field passed to `add` must then hold `n` values
    (a row with 0 instances clears the entity at that time, e.g. no box on this step).
    An entity whose fields are named up front gets its clearing rows even when no row
    ever holds an instance, so every step has its row.
    """

    def __init__(self, path: str, archetype: str, with_step: bool = True, fields: Sequence[str] = ()) -> None:
        self.path = path
        self.archetype = archetype
        self.with_step = with_step
        self.steps: list[int] = []
        self.times: list[int] = []
        self.lengths: list[int] = []
        self.fields: dict[str, list[Any]] = {name: [] for name in fields}   # known up front: clears are rows too
        self.nbytes = 0                     # blob bytes held (see `CHUNK_BYTES`)

    def __len__(self) -> int:
        return len(self.times)

    def add(self, step: int, t_ns: int, n: int = 1, **fields: Sequence[Any]) -> None:
        held = self.fields
        for name, values in fields.items():
            if len(values) != n:
                raise ValueError(f"{self.path}: field {name} has {len(values)} values for {n} instances")
            column = held.get(name)
            if column is None:
                column = held[name] = []
            column += values
            if name in BLOB_FIELDS:
                self.nbytes += sum(len(v) for v in values)
        self.steps.append(step)
        self.times.append(t_ns)
        self.lengths.append(n)

    def clear(self, step: int, t_ns: int) -> None:
        """A row with no instances."""
        self.add(step, t_ns, 0, **{name: [] for name in self.fields})

    def drain(self, factory: ChunkFactory) -> Chunk | None:
        """The collected rows as one chunk (None when there are none); starts over."""
        if not self.times or not self.fields:     # nothing ever shown: nothing to clear either
            self.steps, self.times, self.lengths = [], [], []
            return None
        if any(len(v) != sum(self.lengths) for v in self.fields.values()):
            raise ValueError(f"{self.path}: a field was not given in every non-empty row")
        chunk = factory.temporal(self.path, self.steps if self.with_step else None, self.times,
                                 archetype_columns(self.archetype, self.fields, self.lengths))
        self.steps, self.times, self.lengths = [], [], []
        self.fields = {name: [] for name in self.fields}
        self.nbytes = 0
        return chunk
