"""Rerun's component columns as plain Arrow: the archetype fields an owmm view logs.

rerun-sdk's Python archetype classes build these same columns, but importing the SDK's
Python layer costs about half a second per process (it defines every archetype, component
and blueprint class up front) — more than converting a whole episode. The view builds its
columns with pyarrow instead and hands the record batches to the SDK's native layer
(`rerun_bindings`), the same place the SDK's classes send theirs. `ARCHETYPES` is the part
of Rerun's data model the view uses; `tests/test_view_components.py` checks every entry and
every encoder against the installed rerun-sdk's own classes, so an upgrade that changes one
fails the tests, not the user's file.

A column is given as one Python value per instance (what the SDK's archetype constructors
take, in the same shapes: ``[x, y]`` positions, ``(r, g, b)`` colours, 3×3 matrices, …)
and becomes one flat Arrow array of the component's type; `columns.Series` wraps it in the
per-row lists of a chunk.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa

F32 = pa.float32()


def _fsl(n: int, item: pa.DataType = F32) -> pa.DataType:
    return pa.list_(pa.field("item", item, nullable=False), n)


BLOB = pa.list_(pa.field("item", pa.uint8(), nullable=False))
"""rerun.components.Blob / ImageBuffer: the bytes of one image."""
IMAGE_FORMAT = pa.struct([pa.field("width", pa.uint32(), nullable=False),
                          pa.field("height", pa.uint32(), nullable=False),
                          pa.field("pixel_format", pa.uint8()), pa.field("color_model", pa.uint8()),
                          pa.field("channel_datatype", pa.uint8())])
LINE_STRIP3D = pa.list_(pa.field("item", _fsl(3), nullable=False))
_BOUNDARY = pa.dense_union([pa.field("_null_markers", pa.null()),
                            pa.field("CursorRelative", pa.int64(), nullable=False),
                            pa.field("Absolute", pa.int64(), nullable=False),
                            pa.field("Infinite", pa.null())], type_codes=[0, 1, 2, 3])
VISIBLE_TIME_RANGE = pa.struct([pa.field("timeline", pa.utf8(), nullable=False),
                                pa.field("range", pa.struct([pa.field("start", _BOUNDARY),
                                                             pa.field("end", _BOUNDARY)]), nullable=False)])

CHANNEL_DATATYPES = {"U8": 6, "I8": 7, "U16": 8, "I16": 9, "U32": 10, "I32": 11, "U64": 12, "I64": 13,
                     "F16": 33, "F32": 34, "F64": 35}
"""rerun.datatypes.ChannelDatatype."""
COLOR_MODELS = {"L": 1, "RGB": 2, "RGBA": 3, "BGR": 4, "BGRA": 5}
"""rerun.datatypes.ColorModel."""
COLORMAP_RVIZ_MAP = 10
"""rerun.components.Colormap.RvizMap: ROS map colours (free, occupied, unknown)."""
RIGHT_HAND_Z_UP = (3, 5, 1)
"""rerun.components.ViewCoordinates.RIGHT_HAND_Z_UP (x right, y forward, z up)."""


@dataclass(frozen=True)
class ImageFormat:
    """rerun.components.ImageFormat of a raw image buffer (pixel_format is never used here)."""
    width: int
    height: int
    channel_datatype: str               # a key of CHANNEL_DATATYPES
    color_model: str | None = None      # a key of COLOR_MODELS; None for depth

    def as_struct(self) -> dict[str, int | None]:
        return {"width": self.width, "height": self.height, "pixel_format": None,
                "color_model": COLOR_MODELS[self.color_model] if self.color_model is not None else None,
                "channel_datatype": CHANNEL_DATATYPES[self.channel_datatype]}


def _floats(n: int) -> Callable[[Sequence[Any]], pa.Array]:
    def encode(values: Sequence[Any]) -> pa.Array:
        flat = np.asarray(values, dtype=np.float32).reshape(-1)
        if flat.size != n * len(values):
            raise ValueError(f"expected {len(values)} values of {n} numbers")
        return pa.FixedSizeListArray.from_arrays(pa.array(flat), type=_fsl(n))
    return encode


def _mat3(values: Sequence[Any]) -> pa.Array:
    """3×3 matrices, stored column-major as Rerun does."""
    m = np.asarray(values, dtype=np.float32).reshape(-1, 3, 3)
    return pa.FixedSizeListArray.from_arrays(pa.array(m.transpose(0, 2, 1).reshape(-1)), type=_fsl(9))


def _scalar(t: pa.DataType) -> Callable[[Sequence[Any]], pa.Array]:
    def encode(values: Sequence[Any]) -> pa.Array:
        return pa.array(values, type=t)
    return encode


def _colors(values: Sequence[Sequence[int]]) -> pa.Array:
    """(r, g, b[, a]) in 0–255 as Rerun's packed 0xRRGGBBAA."""
    packed = []
    for c in values:
        r, g, b = (int(v) for v in c[:3])
        a = int(c[3]) if len(c) > 3 else 255
        packed.append((r << 24) | (g << 16) | (b << 8) | a)
    return pa.array(packed, type=pa.uint32())


def offsets(lengths: Sequence[int]) -> pa.Array:
    """Arrow list offsets (int32) for consecutive lists of `lengths`."""
    out = np.zeros(len(lengths) + 1, dtype=np.int32)
    np.cumsum(lengths, out=out[1:])
    return pa.array(out)


def blob_array(items: Sequence[Any]) -> pa.Array:
    """Byte strings (or buffers) as one Arrow array of Rerun's Blob type: one
    concatenation, where converting item by item would dominate an image column's cost."""
    views = [x if isinstance(x, bytes) else memoryview(x).cast("B") for x in items]
    joined = b"".join(views)
    inner = pa.Array.from_buffers(pa.uint8(), len(joined), [None, pa.py_buffer(joined)])
    return pa.ListArray.from_arrays(offsets([len(v) for v in views]), inner, type=BLOB)


def _formats(values: Sequence[ImageFormat]) -> pa.Array:
    return pa.array([f.as_struct() for f in values], type=IMAGE_FORMAT)


def _strips(values: Sequence[Sequence[Sequence[float]]]) -> pa.Array:
    """Line strips (each a list of 3D points)."""
    points = _floats(3)([p for s in values for p in s])
    return pa.ListArray.from_arrays(offsets([len(s) for s in values]), points, type=LINE_STRIP3D)


def _uuids(values: Sequence[bytes]) -> pa.Array:
    flat = np.frombuffer(b"".join(values), dtype=np.uint8)
    return pa.FixedSizeListArray.from_arrays(pa.array(flat), type=_fsl(16, pa.uint8()))


def _view_coordinates(values: Sequence[Sequence[int]]) -> pa.Array:
    flat = np.asarray(values, dtype=np.uint8).reshape(-1)
    return pa.FixedSizeListArray.from_arrays(pa.array(flat), type=_fsl(3, pa.uint8()))


INFINITE = "infinite"
Boundary = str | tuple[str, int]
"""A visible time range end: `INFINITE`, ``("cursor", offset)`` or ``("absolute", time)``."""
_BOUNDARY_CODES = {"cursor": 1, "absolute": 2}


def _boundaries(values: Sequence[Boundary]) -> pa.Array:
    codes, offsets = [], []
    ints: dict[int, list[int]] = {1: [], 2: []}
    infinite = 0
    for b in values:
        if b == INFINITE:
            codes.append(3)
            offsets.append(infinite)
            infinite += 1
        else:
            kind, t = b
            code = _BOUNDARY_CODES[kind]
            codes.append(code)
            offsets.append(len(ints[code]))
            ints[code].append(int(t))
    children = [pa.nulls(0, pa.null()), pa.array(ints[1], pa.int64()), pa.array(ints[2], pa.int64()),
                pa.nulls(infinite, pa.null())]
    return pa.Array.from_buffers(_BOUNDARY, len(codes), [None, pa.py_buffer(np.asarray(codes, np.int8).tobytes()),
                                                         pa.py_buffer(np.asarray(offsets, np.int32).tobytes())],
                                 children=children)


def _time_ranges(values: Sequence[tuple[str, Boundary, Boundary]]) -> pa.Array:
    """(timeline, start, end) visible time ranges."""
    timelines = pa.array([v[0] for v in values], pa.utf8())
    ranges = pa.StructArray.from_arrays([_boundaries([v[1] for v in values]), _boundaries([v[2] for v in values])],
                                        fields=list(VISIBLE_TIME_RANGE.field("range").type))
    return pa.StructArray.from_arrays([timelines, ranges], fields=list(VISIBLE_TIME_RANGE))


@dataclass(frozen=True)
class Component:
    """One archetype field: its descriptor and how its values become Arrow."""
    archetype: str              # the archetype's full name, e.g. rerun.archetypes.Boxes2D
    field: str                  # e.g. half_sizes
    component_type: str         # e.g. rerun.components.HalfSize2D
    encode: Callable[[Sequence[Any]], pa.Array]

    @property
    def name(self) -> str:
        """The column's name and component identifier: ``Boxes2D:half_sizes``."""
        return f"{self.archetype.rsplit('.', 1)[-1]}:{self.field}"

    def metadata(self) -> dict[str, str]:
        return {"rerun:kind": "data", "rerun:component": self.name, "rerun:archetype": self.archetype,
                "rerun:component_type": self.component_type}


_STRING, _F32, _F64, _U8, _U32 = (_scalar(t) for t in (pa.utf8(), F32, pa.float64(), pa.uint8(), pa.uint32()))
_C = "rerun.components."
_B = "rerun.blueprint.components."
_FIELDS: dict[str, dict[str, tuple[str, Callable[[Sequence[Any]], pa.Array]]]] = {
    "rerun.archetypes.Boxes2D": {"centers": (_C + "Position2D", _floats(2)), "half_sizes": (_C + "HalfSize2D", _floats(2)),
                                 "labels": (_C + "Text", _STRING), "colors": (_C + "Color", _colors)},
    "rerun.archetypes.Points2D": {"positions": (_C + "Position2D", _floats(2)), "colors": (_C + "Color", _colors),
                                  "radii": (_C + "Radius", _F32)},
    "rerun.archetypes.Points3D": {"positions": (_C + "Position3D", _floats(3)), "colors": (_C + "Color", _colors),
                                  "radii": (_C + "Radius", _F32), "labels": (_C + "Text", _STRING)},
    "rerun.archetypes.LineStrips3D": {"strips": (_C + "LineStrip3D", _strips), "colors": (_C + "Color", _colors),
                                      "radii": (_C + "Radius", _F32)},
    "rerun.archetypes.Transform3D": {"translation": (_C + "Translation3D", _floats(3)),
                                     "quaternion": (_C + "RotationQuat", _floats(4)),
                                     "parent_frame": (_C + "TransformFrameId", _STRING),
                                     "child_frame": (_C + "TransformFrameId", _STRING)},
    "rerun.archetypes.Pinhole": {"image_from_camera": (_C + "PinholeProjection", _mat3),
                                 "resolution": (_C + "Resolution", _floats(2)),
                                 "image_plane_distance": (_C + "ImagePlaneDistance", _F32),
                                 "color": (_C + "Color", _colors), "line_width": (_C + "Radius", _F32)},
    "rerun.archetypes.EncodedImage": {"blob": (_C + "Blob", blob_array), "media_type": (_C + "MediaType", _STRING)},
    "rerun.archetypes.DepthImage": {"buffer": (_C + "ImageBuffer", blob_array), "format": (_C + "ImageFormat", _formats),
                                    "meter": (_C + "DepthMeter", _F32)},
    "rerun.archetypes.GridMap": {"data": (_C + "ImageBuffer", blob_array), "format": (_C + "ImageFormat", _formats),
                                 "cell_size": (_C + "CellSize", _F32), "translation": (_C + "Translation3D", _floats(3)),
                                 "quaternion": (_C + "RotationQuat", _floats(4)), "colormap": (_C + "Colormap", _U8)},
    "rerun.archetypes.TextDocument": {"text": (_C + "Text", _STRING), "media_type": (_C + "MediaType", _STRING)},
    "rerun.archetypes.Scalars": {"scalars": (_C + "Scalar", _F64)},
    "rerun.archetypes.SeriesLines": {"names": (_C + "Name", _STRING), "colors": (_C + "Color", _colors)},
    "rerun.archetypes.ViewCoordinates": {"xyz": (_C + "ViewCoordinates", _view_coordinates)},
    "rerun.archetypes.RecordingInfo": {"name": (_C + "Name", _STRING)},
    "rerun.blueprint.archetypes.ViewBlueprint": {"class_identifier": (_B + "ViewClass", _STRING),
                                                 "display_name": (_C + "Name", _STRING),
                                                 "space_origin": (_B + "ViewOrigin", _STRING)},
    "rerun.blueprint.archetypes.ViewContents": {"query": (_B + "QueryExpression", _STRING)},
    "rerun.blueprint.archetypes.ContainerBlueprint": {
        "container_kind": (_B + "ContainerKind", _U8), "display_name": (_C + "Name", _STRING),
        "contents": (_B + "IncludedContent", _STRING), "col_shares": (_B + "ColumnShare", _F32),
        "row_shares": (_B + "RowShare", _F32), "active_tab": (_B + "ActiveTab", _STRING),
        "grid_columns": (_B + "GridColumns", _U32)},
    "rerun.blueprint.archetypes.ViewportBlueprint": {"root_container": (_B + "RootContainer", _uuids)},
    "rerun.blueprint.archetypes.PanelBlueprint": {"state": (_B + "PanelState", _U8)},
    "rerun.blueprint.archetypes.TimePanelBlueprint": {"state": (_B + "PanelState", _U8),
                                                      "timeline": (_B + "TimelineName", _STRING)},
    "rerun.blueprint.archetypes.VisibleTimeRanges": {"ranges": (_B + "VisibleTimeRange", _time_ranges)},
}

ARCHETYPES: dict[str, dict[str, Component]] = {
    arch.rsplit(".", 1)[-1]: {f: Component(arch, f, ctype, enc) for f, (ctype, enc) in fields.items()}
    for arch, fields in _FIELDS.items()}
"""Short archetype name (``Boxes2D``) → field → `Component`."""


def component(archetype: str, field: str) -> Component:
    try:
        return ARCHETYPES[archetype][field]
    except KeyError:
        raise KeyError(f"{archetype}.{field} is not a component the view knows") from None


@dataclass(frozen=True)
class AnyValue:
    """A free-form component (rerun's AnyValues): no archetype, no component type."""
    name: str
    encode: Callable[[Sequence[Any]], pa.Array]

    def metadata(self) -> dict[str, str]:
        return {"rerun:kind": "data", "rerun:component": self.name}


def any_value(name: str, value: Any) -> AnyValue:
    """The AnyValues column for one Python value (str, bool, int or float, as rerun types them)."""
    t = pa.bool_() if isinstance(value, bool) else pa.int64() if isinstance(value, int) else \
        pa.float64() if isinstance(value, float) else pa.utf8()
    return AnyValue(name, _scalar(t))


Column = Component | AnyValue


@dataclass(frozen=True)
class Instances:
    """One row of an archetype: each field holds its list of instance values (lengths may
    differ, as in rerun: one colour for many points)."""
    archetype: str
    fields: dict[str, Sequence[Any]]

    def columns(self) -> list[tuple[Column, Sequence[Any]]]:
        return [(component(self.archetype, f), v) for f, v in self.fields.items() if v is not None]


def archetype(kind: str, /, **fields: Sequence[Any] | None) -> Instances:
    """One row of archetype `kind` (``"Pinhole"``, …); fields left None are not logged."""
    for f in fields:
        component(kind, f)        # fail early on a misspelt field
    return Instances(kind, {f: v for f, v in fields.items() if v is not None})


def any_values(**values: Any) -> list[tuple[Column, Sequence[Any]]]:
    """rerun's AnyValues: one free-form component per keyword, one instance each."""
    return [(any_value(k, v), [v]) for k, v in values.items()]
