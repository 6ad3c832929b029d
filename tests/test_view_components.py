"""The view's Arrow columns against rerun-sdk's own classes.

The view builds Rerun's chunks with pyarrow (`replayers.view.components`) rather than
through the SDK's Python archetype classes, which take half a second to import. These
tests build the same rows both ways — each archetype the view logs, with the shapes of
values the view gives it, and the whole default blueprint — and require the same columns:
names, Arrow types, descriptors and values. A rerun-sdk upgrade that changes any of them
fails here.
"""

from __future__ import annotations

import uuid
from typing import Any

import pyarrow as pa
import pytest
import rerun as rr
import rerun.blueprint as rrb
from rerun.chunk import Chunk

from replayers.view import blueprint as bp
from replayers.view import entities as E
from replayers.view.columns import ChunkFactory, archetype_columns
from replayers.view.components import (
    ARCHETYPES,
    COLORMAP_RVIZ_MAP,
    RIGHT_HAND_Z_UP,
    ImageFormat,
    any_values,
    archetype,
)
from replayers.view.ids import IdSource

K = [[256.0, 0.0, 255.5], [0.0, 250.0, 200.25], [0.0, 0.0, 1.0]]
PNG = b"\x89PNG\r\n\x1a\n" + bytes(range(40))


def _sdk_row(*entities: Any) -> list[Any]:
    """One row of SDK archetypes as the component columns `Chunk.from_columns` takes."""
    cols = []
    for entity in entities:
        batches = entity.as_component_batches() if hasattr(entity, "as_component_batches") else entity
        for b in batches:
            arr = b.as_arrow_array()
            if arr is not None:
                cols.append(b.partition([len(arr)]))
    return cols


def _columns(rb: pa.RecordBatch) -> dict[str, tuple[pa.DataType, dict[bytes, bytes], list[Any]]]:
    """Component columns by name: type, descriptor metadata, values (ids left out)."""
    out = {}
    for f, col in zip(rb.schema, rb.columns, strict=True):
        md = dict(f.metadata or {})
        if md.get(b"rerun:kind") == b"data":
            out[f.name] = (f.type, md, col.to_pylist())
    return out


def _ours(*rows: Any) -> dict[str, Any]:
    return _columns(ChunkFactory(IdSource("t"), 0).static("/t", *rows).to_record_batch())


def _sdk(*entities: Any) -> dict[str, Any]:
    return _columns(Chunk.from_columns("/t", indexes=[], columns=_sdk_row(*entities)).to_record_batch())


CASES: list[tuple[str, Any, Any]] = [
    ("Boxes2D", archetype("Boxes2D", centers=[[1.5, 2.0], [3.0, 4.0]], half_sizes=[[1.0, 1.0], [2.0, 0.5]],
                          labels=["a", "b"], colors=[(255, 190, 0), (1, 2, 3)]),
     rr.Boxes2D(centers=[[1.5, 2.0], [3.0, 4.0]], half_sizes=[[1.0, 1.0], [2.0, 0.5]], labels=["a", "b"],
                colors=[(255, 190, 0), (1, 2, 3)])),
    ("Points2D", archetype("Points2D", positions=[[10.0, 20.5]], colors=[(230, 40, 230)], radii=[4.0]),
     rr.Points2D(positions=[[10.0, 20.5]], colors=[(230, 40, 230)], radii=[4.0])),
    ("Points3D", archetype("Points3D", positions=[[0.1, 0.2, 0.3]], radii=[0.08], colors=[(255, 120, 0)],
                           labels=["object: mug"]),
     rr.Points3D([[0.1, 0.2, 0.3]], radii=[0.08], colors=[(255, 120, 0)], labels=["object: mug"])),
    ("LineStrips3D", archetype("LineStrips3D", strips=[[[0, 0, 0], [1, 2, 3]], [[4, 5, 6], [7, 8, 9], [1, 1, 1]]],
                               colors=[(70, 150, 255), (0, 0, 0)], radii=[0.03, 0.02]),
     rr.LineStrips3D([[[0, 0, 0], [1, 2, 3]], [[4, 5, 6], [7, 8, 9], [1, 1, 1]]], colors=[(70, 150, 255), (0, 0, 0)],
                     radii=[0.03, 0.02])),
    ("Transform3D", archetype("Transform3D", translation=[[1.0, 2.0, 3.0]], quaternion=[[0.1, 0.2, 0.3, 0.927]]),
     rr.Transform3D(translation=[1.0, 2.0, 3.0], quaternion=rr.Quaternion(xyzw=[0.1, 0.2, 0.3, 0.927]))),
    ("Transform3D frames", archetype("Transform3D", parent_frame=["tf#/world/robot"], child_frame=["fetch/base_link"]),
     rr.Transform3D(parent_frame="tf#/world/robot", child_frame="fetch/base_link")),
    ("Pinhole", archetype("Pinhole", image_from_camera=[K], resolution=[[512, 480]], image_plane_distance=[0.4]),
     rr.Pinhole(image_from_camera=K, resolution=[512, 480], image_plane_distance=0.4)),
    ("Pinhole style", archetype("Pinhole", color=[(150, 150, 150)], line_width=[0.004]),
     rr.Pinhole.from_fields(color=(150, 150, 150), line_width=0.004)),
    ("EncodedImage", archetype("EncodedImage", blob=[PNG], media_type=["image/png"]),
     rr.EncodedImage(contents=PNG, media_type="image/png")),
    ("DepthImage U16", archetype("DepthImage", buffer=[bytes(24)], format=[ImageFormat(4, 3, "U16")], meter=[1000.0]),
     rr.DepthImage.from_fields(buffer=bytes(24), format=rr.components.ImageFormat(width=4, height=3,
                                                                                   channel_datatype="U16"),
                               meter=1000.0)),
    ("DepthImage F32", archetype("DepthImage", buffer=[bytes(48)], format=[ImageFormat(4, 3, "F32")], meter=[1.0]),
     rr.DepthImage.from_fields(buffer=bytes(48), format=rr.components.ImageFormat(width=4, height=3,
                                                                                   channel_datatype="F32"),
                               meter=1.0)),
    ("GridMap", archetype("GridMap", data=[bytes([0, 100, 255, 0, 0, 100])],
                          format=[ImageFormat(3, 2, "U8", color_model="L")], cell_size=[0.05],
                          translation=[[-1.0, -2.0, 0.0]], quaternion=[[0.0, 0.0, 0.0, 1.0]],
                          colormap=[COLORMAP_RVIZ_MAP]),
     rr.GridMap(data=bytes([0, 100, 255, 0, 0, 100]),
                format=rr.components.ImageFormat(width=3, height=2, color_model="L", channel_datatype="U8"),
                cell_size=0.05, translation=[-1.0, -2.0, 0.0], quaternion=rr.Quaternion(xyzw=[0.0, 0.0, 0.0, 1.0]),
                colormap=rr.components.Colormap.RvizMap)),
    ("TextDocument", archetype("TextDocument", text=["### hi\n"], media_type=["text/markdown"]),
     rr.TextDocument("### hi\n", media_type="text/markdown")),
    ("Scalars", archetype("Scalars", scalars=[0.25]), rr.Scalars(0.25)),
    ("SeriesLines", archetype("SeriesLines", names=["latency (s)"], colors=[(120, 120, 255)]),
     rr.SeriesLines(names=["latency (s)"], colors=[(120, 120, 255)])),
    ("ViewCoordinates", archetype("ViewCoordinates", xyz=[RIGHT_HAND_Z_UP]), rr.ViewCoordinates.RIGHT_HAND_Z_UP),
    ("RecordingInfo", archetype("RecordingInfo", name=["ep-1"]), rr.archetypes.RecordingInfo(name="ep-1")),
    ("AnyValues", any_values(task="t", seed=3, ok=True, x=1.5), rr.AnyValues(task="t", seed=3, ok=True, x=1.5)),
]


@pytest.mark.parametrize(("name", "ours", "sdk"), CASES, ids=[c[0] for c in CASES])
def test_each_archetype_matches_the_sdk(name: str, ours: Any, sdk: Any) -> None:
    mine, theirs = _ours(ours), _sdk(sdk)
    assert mine.keys() == theirs.keys()
    for col, (t, md, values) in theirs.items():
        assert mine[col][0] == t, col
        assert mine[col][1] == md, col
        assert mine[col][2] == values, col


def test_every_catalogued_field_is_exercised() -> None:
    """Each component in the catalogue is checked by a case above (a field added to the
    catalogue needs its case)."""
    checked = {n for _name, ours, _sdk in CASES if hasattr(ours, "archetype")
               for n in (f"{ours.archetype}:{f}" for f in ours.fields)}
    blueprint_archetypes = {"ViewBlueprint", "ViewContents", "ContainerBlueprint", "ViewportBlueprint",
                            "PanelBlueprint", "TimePanelBlueprint", "VisibleTimeRanges"}
    data = {f"{a}:{f}" for a, fields in ARCHETYPES.items() if a not in blueprint_archetypes for f in fields}
    assert data <= checked, sorted(data - checked)


def test_many_rows_partition_like_the_sdk() -> None:
    """Rows of 1, 0 and 2 instances (a box, a cleared step, two boxes)."""
    fields = {"centers": [[1, 2], [3, 4], [5, 6]], "half_sizes": [[1, 1], [2, 2], [3, 3]],
              "labels": ["a", "b", "c"], "colors": [(1, 2, 3)] * 3}
    mine = dict((c.name, a) for c, a in archetype_columns("Boxes2D", fields, [1, 0, 2]))
    theirs = rr.Boxes2D.columns(**fields).partition([1, 0, 2])
    assert len(mine) == len(theirs)
    for col in theirs:
        arr = col.as_arrow_array()
        name = col.component_descriptor().component
        assert mine[name].type == arr.type and mine[name].to_pylist() == arr.to_pylist(), name


class _Capture:
    """Stands in for a blueprint stream: keeps what `rerun.blueprint` logs, in order."""

    def __init__(self) -> None:
        self.logged: list[tuple[str, list[Any]]] = []

    def set_time(self, *_: Any, **__: Any) -> None:
        pass

    def log(self, path: str, entity: Any, *extra: Any, static: bool = False) -> None:
        assert not static
        self.logged.append(("/" + path.removeprefix("/"), [entity, *extra]))


def _sdk_blueprint(ours: bp.Blueprint) -> rrb.Blueprint:
    """The same layout in `rerun.blueprint` terms, with our ids."""
    def node(n: bp.View | bp.Container) -> Any:
        if isinstance(n, bp.View):
            cls = {"2D": rrb.Spatial2DView, "3D": rrb.Spatial3DView, "TextDocument": rrb.TextDocumentView,
                   "TimeSeries": rrb.TimeSeriesView}[n.kind]
            overrides = {e: rrb.VisibleTimeRanges([rr.VisibleTimeRange(
                tl, start=rr.TimeRangeBoundary.infinite(), end=rr.TimeRangeBoundary.cursor_relative())
                for tl, _s, _e in ranges]) for e, ranges in n.overrides.items()}
            kwargs: dict[str, Any] = {"origin": n.origin, "name": n.name}
            if list(n.contents) != ["$origin/**"]:
                kwargs["contents"] = list(n.contents)
            if overrides:
                kwargs["overrides"] = overrides
            v = cls(**kwargs)
        else:
            cls = {"tabs": rrb.Tabs, "horizontal": rrb.Horizontal, "vertical": rrb.Vertical, "grid": rrb.Grid}[n.kind]
            kwargs = {"name": n.name}
            if n.column_shares is not None:
                kwargs["column_shares"] = n.column_shares
            if n.row_shares is not None:
                kwargs["row_shares"] = n.row_shares
            if n.active_tab is not None:
                kwargs["active_tab"] = n.active_tab
            if n.grid_columns is not None:
                kwargs["grid_columns"] = n.grid_columns
            v = cls(*[node(c) for c in n.contents], **kwargs)
        v.id = uuid.UUID(str(n.id))
        return v
    return rrb.Blueprint(node(ours.root), rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
                         rrb.TimePanel(timeline=ours.time_panel_timeline, state="expanded"))


@pytest.mark.parametrize("model", [None, "fake-vlm"])
def test_blueprint_matches_rerun_blueprint(model: str | None) -> None:
    ours = bp.fix_ids(bp.default_blueprint([1, 2, 3], model), "ep-1")
    capture = _Capture()
    _sdk_blueprint(ours)._log_to_stream(capture)  # type: ignore[arg-type]  # noqa: SLF001 - the SDK's own serialiser
    chunks = bp.blueprint_chunks(ours, ChunkFactory(IdSource("ep-1/blueprint"), 0))
    assert [c.entity_path for c in chunks] == [p for p, _ in capture.logged]
    for chunk, (path, entities) in zip(chunks, capture.logged, strict=True):
        assert _columns(chunk.to_record_batch()) == _sdk(*entities), path
        assert chunk.timeline_names == [bp.BLUEPRINT_TIMELINE]
    assert any(p.endswith(f"overrides{E.TRAJECTORY}/visualizers") for p, _ in capture.logged)


def test_time_ranges_of_every_boundary_kind_match_the_sdk() -> None:
    from replayers.view.components import INFINITE
    ours = archetype("VisibleTimeRanges", ranges=[("step", ("absolute", 3), ("cursor", -2)),
                                                  ("sim_time", INFINITE, ("absolute", 7)),
                                                  ("other", ("cursor", 4), INFINITE)])
    b = rr.TimeRangeBoundary
    sdk = rrb.VisibleTimeRanges([rr.VisibleTimeRange("step", start=b.absolute(seq=3), end=b.cursor_relative(seq=-2)),
                                 rr.VisibleTimeRange("sim_time", start=b.infinite(), end=b.absolute(seq=7)),
                                 rr.VisibleTimeRange("other", start=b.cursor_relative(seq=4), end=b.infinite())])
    assert _ours(ours) == _sdk(sdk)
