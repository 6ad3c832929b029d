"""The default layout, so that the first screen answers: what did the robot see, what did
the model say, what happened.

Top row, left to right: the head-camera image with the action's box and target (what it
saw and where the model pointed), the step summary (what the model said, with the raw
answer, prompt, reasoning, summarization and records one tab away), and the 3D world
(what happened: the robot, its trajectory so far, the planned path, the targets). Bottom
row: the scene frames with the retrieved one framed, the depth image, and the plots.

The layout is a small tree of `View` and `Container` nodes that `blueprint_chunks` turns
into Rerun's blueprint chunks, entity by entity and in the order ``rerun.blueprint`` logs
them (children before their container; a view's contents, then the view, then its
overrides). For a file the blueprint must be as deterministic as the data: the views and
containers get ids derived from the recording id (`fix_ids`), the chunks ids from
`ids.IdSource`. `tests/test_view_components.py` checks the chunks against the SDK's own
``rerun.blueprint`` for the same layout.
"""

from __future__ import annotations

import hashlib
import uuid
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import rerun_bindings as bindings

from replayers.view import entities as E
from replayers.view.columns import SIM_TIME, STEP, Chunk, ChunkFactory
from replayers.view.components import INFINITE, Instances, archetype

BLUEPRINT_TIMELINE = "blueprint"
CONTAINER_KINDS = {"tabs": 1, "horizontal": 2, "vertical": 3, "grid": 4}
"""rerun.blueprint.components.ContainerKind."""
PANEL_STATES = {"hidden": 1, "collapsed": 2, "expanded": 3}
"""rerun.blueprint.components.PanelState."""
SO_FAR = tuple((tl, INFINITE, ("cursor", 0)) for tl in (STEP, SIM_TIME))
"""Visible time range "everything up to the time cursor", on both timelines."""


@dataclass
class View:
    """A view: its class ("2D", "3D", "TextDocument", "TimeSeries"), origin and contents;
    `overrides` gives entities their own visible time ranges."""
    kind: str
    origin: str
    name: str
    contents: Sequence[str] = ("$origin/**",)
    overrides: dict[str, Sequence[tuple[str, Any, Any]]] = field(default_factory=dict)
    id: uuid.UUID = field(default_factory=uuid.uuid4)

    @property
    def path(self) -> str:
        return f"view/{self.id}"


@dataclass
class Container:
    kind: str                                   # a key of CONTAINER_KINDS
    contents: Sequence[View | Container]
    name: str | None = None
    column_shares: Sequence[float] | None = None
    row_shares: Sequence[float] | None = None
    active_tab: int | None = None
    grid_columns: int | None = None
    id: uuid.UUID = field(default_factory=uuid.uuid4)

    @property
    def path(self) -> str:
        return f"container/{self.id}"


@dataclass
class Blueprint:
    root: Container
    time_panel_timeline: str = STEP
    panels: dict[str, str] = field(default_factory=lambda: {
        "blueprint_panel": "collapsed", "selection_panel": "collapsed", "time_panel": "expanded"})


def _text(origin: str, name: str) -> View:
    return View("TextDocument", origin, name)


def default_blueprint(scene_frames: Sequence[int], replay_model: str | None = None) -> Blueprint:
    ego = View("2D", E.EGO, "Head camera (what the robot saw)", contents=["+ $origin/rgb/**"])
    docs = [_text(E.TEXT_STEP, "Step (what the model said)"), _text(E.TEXT_ANSWER, "Raw answer"),
            _text(E.TEXT_PROMPT, "Prompt"), _text(E.TEXT_REASONING, "Reasoning"),
            _text(E.TEXT_SUMMARIZATION, "Summarization"), _text(E.TEXT_RECORD, "Step record"),
            _text(E.TEXT_TASK, "Task")]
    if replay_model is not None:
        docs[1:1] = [_text(E.TEXT_REPLAY_ANSWER, f"Replay answer ({replay_model})"),
                     _text(E.TEXT_REPLAY_RECORD, "Replay record")]
    world = View("3D", E.WORLD, "World (what happened)", contents=["+ $origin/**", f"- {E.EGO_DEPTH}"],
                 overrides={E.TRAJECTORY: SO_FAR})
    frames = Container("grid", [View("2D", E.scene_frame(i), f"Image-{i}") for i in scene_frames],
                       name="Scene frames", grid_columns=4)
    depth = View("2D", E.EGO, "Depth", contents=["+ $origin/depth"])
    plots = Container("vertical", [
        View("TimeSeries", E.SCORES, "Per-step scores"),
        View("TimeSeries", E.METRICS, "Latency & errors", contents=["+ $origin/**", f"- {E.SCORES}/**"])])
    layout = Container("vertical", [
        Container("horizontal", [ego, Container("tabs", docs, active_tab=0), world], column_shares=[2.0, 1.4, 2.2]),
        Container("horizontal", [frames, depth, plots], column_shares=[2.2, 1.0, 1.6])],
        row_shares=[3.0, 2.0])
    return Blueprint(layout)


def _parts(node: View | Container) -> Iterable[View | Container]:
    yield node
    if isinstance(node, Container):
        for sub in node.contents:
            yield from _parts(sub)


def fix_ids(blueprint: Blueprint, seed: str) -> Blueprint:
    """Replace the random view/container ids with ones derived from `seed` and tree position."""
    for n, node in enumerate(_parts(blueprint.root)):
        node.id = uuid.UUID(bytes=hashlib.sha256(f"{seed}/{n}".encode()).digest()[:16], version=4)
    return blueprint


def _logged(node: View | Container) -> Iterable[tuple[str, Instances]]:
    """(entity path, row) of a node and its children, in rerun.blueprint's order."""
    if isinstance(node, View):
        yield f"/{node.path}/ViewContents", archetype("ViewContents", query=list(node.contents))
        yield f"/{node.path}", archetype("ViewBlueprint", class_identifier=[node.kind], display_name=[node.name],
                                         space_origin=[node.origin])
        for entity, ranges in node.overrides.items():
            yield (f"/{node.path}/ViewContents/overrides/{entity.removeprefix('/')}/visualizers",
                   archetype("VisibleTimeRanges", ranges=list(ranges)))
        return
    for sub in node.contents:
        yield from _logged(sub)
    yield f"/{node.path}", archetype(
        "ContainerBlueprint", container_kind=[CONTAINER_KINDS[node.kind]], contents=[s.path for s in node.contents],
        col_shares=node.column_shares, row_shares=node.row_shares,
        grid_columns=[node.grid_columns] if node.grid_columns is not None else None,
        active_tab=[node.contents[node.active_tab].path] if node.active_tab is not None else None,
        display_name=[node.name] if node.name is not None else None)


def blueprint_chunks(blueprint: Blueprint, factory: ChunkFactory) -> list[Chunk]:
    """The blueprint as chunks, as the SDK would log them, with deterministic ids."""
    rows = list(_logged(blueprint.root))
    rows.append(("/viewport", archetype("ViewportBlueprint", root_container=[blueprint.root.id.bytes])))
    for panel, state in blueprint.panels.items():
        if panel == "time_panel":
            rows.append((f"/{panel}", archetype("TimePanelBlueprint", state=[PANEL_STATES[state]],
                                                timeline=[blueprint.time_panel_timeline])))
        else:
            rows.append((f"/{panel}", archetype("PanelBlueprint", state=[PANEL_STATES[state]])))
    return [factory.at(path, BLUEPRINT_TIMELINE, 0, row) for path, row in rows]


def blueprint_storage(chunks: Sequence[Chunk], application_id: str) -> Any:
    """An in-memory blueprint store holding `chunks`, to hand to a sink as its default
    blueprint (`bindings.new_blueprint` + `memory_recording`, as rerun-sdk 0.41's
    `rerun.blueprint.api.create_in_memory_blueprint` does)."""
    stream = bindings.new_blueprint(application_id=application_id, make_default=False, make_thread_default=False,
                                    default_enabled=True)
    bindings.send_chunks(list(chunks), recording=stream)
    return bindings.memory_recording(stream)
