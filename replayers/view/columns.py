"""Rows of one entity, collected step by step and sent as columns through rerun-sdk.

A `Series` gathers the rows of one archetype on one entity — an index on the `step` and
`sim_time` timelines and, per row, any number of instances of the archetype's fields —
and turns them into one `Chunk`: the SDK's own ``Archetype.columns(...).partition(...)``
sent with ``rr.send_columns``. Static rows are ``rr.log(..., static=True)``. The exporter
holds at most a batch of steps per entity, so memory does not grow with the log.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa
import rerun as rr

STEP = "step"
SIM_TIME = "sim_time"
_TIMESTAMP_FROM_NS = 10 * 365 * 24 * 3600 * 1_000_000_000   # stamps past ~1980: wall-clock epoch time

CHUNK_BYTES = 4 * 1024 * 1024
"""An entity holding this many image bytes is sent without waiting for the batch (bounded
memory, and Rerun encodes a few-megabyte chunk faster per byte than a huge one)."""
BLOB_FIELDS = ("blob", "buffer")
"""Fields holding encoded bytes (EncodedImage.blob, DepthImage.buffer), counted against `CHUNK_BYTES`."""

Archetype = type[rr.AsComponents]


def _blob_type() -> pa.DataType:
    """The Arrow type of rerun's Blob and ImageBuffer components, as the SDK builds them."""
    return rr.components.BlobBatch([b"\0"]).as_arrow_array().type


BLOB_TYPE = _blob_type()


def blob_array(items: Sequence[Any]) -> pa.Array:
    """Byte strings (or buffers) as one Arrow array of `BLOB_TYPE`, with one copy: the SDK
    takes an array of its component's type as it is, where its own conversion of a list of
    buffers copies each one twice (a third of an image-heavy export). The bytes are copied
    into a buffer of Arrow's memory pool, not a Python object: the pool hands freed memory
    out again where fresh Python bytes fault every page in anew (half the copy's cost in a
    fresh process), and the SDK's writer thread frees it without waiting for the GIL."""
    views = [x if isinstance(x, bytes) else memoryview(x).cast("B") for x in items]
    offsets = list(itertools.accumulate((len(v) for v in views), initial=0))
    total = offsets[-1]
    values = pa.allocate_buffer(total)
    with memoryview(values).cast("B") as out:
        for v, start, end in zip(views, offsets, offsets[1:]):
            out[start:end] = v
    inner = pa.Array.from_buffers(pa.uint8(), total, [None, values])
    return pa.ListArray.from_arrays(pa.array(offsets, pa.int32()), inner, type=BLOB_TYPE)


def _strips_type() -> pa.DataType:
    """The Arrow type of rerun's LineStrip3D component, as the SDK builds it."""
    return rr.components.LineStrip3DBatch([[[0.0, 0.0, 0.0]]]).as_arrow_array().type


STRIPS_TYPE = _strips_type()


def strips_array(items: Sequence[Sequence[Sequence[float]]]) -> pa.Array:
    """3D line strips (each a sequence of xyz points) as one Arrow array of `STRIPS_TYPE`,
    in one conversion: the SDK's own converts each strip to its own array and joins them
    (most of the cost of a few hundred strips). Points become float32, as the SDK makes them."""
    sizes = np.zeros(len(items) + 1, dtype=np.int32)
    np.cumsum([len(strip) for strip in items], out=sizes[1:])
    points = np.asarray([p for strip in items for p in strip], dtype=np.float32).reshape(-1)
    inner = pa.FixedSizeListArray.from_arrays(pa.array(points), type=STRIPS_TYPE.value_type)
    return pa.ListArray.from_arrays(pa.array(sizes), inner, type=STRIPS_TYPE)


def arrow_field(archetype: Archetype, name: str, values: list[Any]) -> Any:
    """A field's values as `Archetype.columns` takes them: the bulky ones as ready Arrow
    arrays of the component's type (which the SDK takes as they are), the rest as they are."""
    if name in BLOB_FIELDS:
        return blob_array(values)
    if name == "strips" and archetype is rr.LineStrips3D:
        return strips_array(values)
    return values


@dataclass(frozen=True)
class Chunk:
    """One batch for the recording: `columns` on `indexes` (static rows when `indexes` is
    empty), or (indexes None) one static row of `archetypes`, or chunks the SDK made
    (`rerun.chunk.Chunk`, e.g. a URDF's geometry)."""
    path: str
    indexes: Sequence[rr.TimeColumn] | None = None
    columns: Any = None
    archetypes: tuple[rr.AsComponents, ...] = ()
    chunks: tuple[Any, ...] = ()
    nbytes: int = 0                   # image bytes it holds

    def send(self, rec: rr.RecordingStream) -> None:
        # strict: bad data raises here (a damaged log is one error line), not a logged warning
        if self.chunks:
            rec.send_chunks(list(self.chunks))
        elif self.indexes is None:
            rec.log(self.path, *self.archetypes, static=True, strict=True)
        else:
            rr.send_columns(self.path, self.indexes, self.columns, recording=rec, strict=True)


class Timelines:
    """The time columns of one recording.

    `sim_time` is a duration timeline for simulator time (nanoseconds from the sim's
    zero) and a timestamp timeline for logs stamped in epoch time (converted rosbags), so
    the viewer shows "12.3 s" for one and a date for the other.
    """

    def __init__(self, first_stamp_ns: int) -> None:
        self.epoch_time = first_stamp_ns >= _TIMESTAMP_FROM_NS

    def sim_time(self, times_ns: Sequence[int]) -> rr.TimeColumn:
        t = np.asarray(times_ns, dtype=np.int64)
        if self.epoch_time:
            return rr.TimeColumn(SIM_TIME, timestamp=t.astype("datetime64[ns]"))
        return rr.TimeColumn(SIM_TIME, duration=t.astype("timedelta64[ns]"))

    def temporal(self, path: str, steps: Sequence[int] | None, times_ns: Sequence[int], columns: Any) -> Chunk:
        """Rows at `times_ns` on `sim_time` (and at `steps` on `step`, unless None)."""
        indexes = [self.sim_time(times_ns)]
        if steps is not None:
            indexes.append(rr.TimeColumn(STEP, sequence=np.asarray(steps, dtype=np.int64)))
        return Chunk(path, indexes, columns)

    @staticmethod
    def static(path: str, *archetypes: rr.AsComponents) -> Chunk:
        """One static row of `archetypes`."""
        return Chunk(path, None, None, archetypes)

    @staticmethod
    def static_rows(path: str, columns: Any) -> Chunk:
        """Static rows (several: e.g. one transform per fixed joint, as a URDF loader writes them)."""
        return Chunk(path, [], columns)


class Series:
    """The rows of one entity for one archetype, in the order they are added.

    Each row holds `n` instances: every field passed to `add` must then hold `n` values
    (a row with 0 instances clears the entity at that time, e.g. no box on this step).
    An entity whose fields are named up front gets its clearing rows even when no row
    ever holds an instance, so every step has its row.
    """

    def __init__(self, path: str, archetype: Archetype, with_step: bool = True, fields: Sequence[str] = ()) -> None:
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
        """A row with no instances (it adds no value to any field)."""
        self.steps.append(step)
        self.times.append(t_ns)
        self.lengths.append(0)

    def drain(self, timelines: Timelines) -> Chunk | None:
        """The collected rows as one chunk (None when there are none); starts over."""
        if not self.times or not self.fields:     # nothing ever shown: nothing to clear either
            self.steps, self.times, self.lengths = [], [], []
            return None
        if any(len(v) != sum(self.lengths) for v in self.fields.values()):
            raise ValueError(f"{self.path}: a field was not given in every non-empty row")
        fields = {k: arrow_field(self.archetype, k, v) for k, v in self.fields.items()}
        columns = self.archetype.columns(**fields).partition(self.lengths)   # type: ignore[attr-defined]  # each archetype class has columns(); rerun's base class does not declare it
        chunk = timelines.temporal(self.path, self.steps if self.with_step else None, self.times, columns)
        chunk = dataclasses.replace(chunk, nbytes=self.nbytes)
        self.steps, self.times, self.lengths = [], [], []
        self.fields = {name: [] for name in self.fields}
        self.nbytes = 0
        return chunk
