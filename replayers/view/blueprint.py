"""The default layout, so that the first screen answers: what did the robot see, what did
the model say, what happened.

Top row, left to right: the head-camera image with the action's box and target (what it
saw and where the model pointed), the step summary (what the model said, with the raw
answer, prompt, reasoning, summarization and records one tab away), and the 3D world
(what happened: the robot, its trajectory so far, the planned path, the targets). Bottom
row: the scene frames with the retrieved one framed, the depth image, and the plots.

Built with ``rerun.blueprint``. Its views and containers get random ids; `default_blueprint`
gives them ids derived from a seed (the recording id) and their place in the tree instead,
so two exports of one log carry the same layout.
"""

from __future__ import annotations

import hashlib
import uuid
from collections.abc import Iterable, Sequence
from typing import Any

import rerun as rr
import rerun.blueprint as rrb

from replayers.view import entities as E
from replayers.view.columns import SIM_TIME, STEP


def _so_far() -> rrb.VisibleTimeRanges:
    """Visible time range "everything up to the time cursor", on both timelines."""
    return rrb.VisibleTimeRanges([rr.VisibleTimeRange(tl, start=rr.TimeRangeBoundary.infinite(),
                                                      end=rr.TimeRangeBoundary.cursor_relative())
                                  for tl in (STEP, SIM_TIME)])


def _text(origin: str, name: str) -> rrb.TextDocumentView:
    return rrb.TextDocumentView(origin=origin, name=name)


def nodes(node: Any) -> Iterable[Any]:
    """A container and everything in it, depth first."""
    yield node
    for sub in getattr(node, "contents", None) or ():
        if isinstance(sub, (rrb.View, rrb.Container)):
            yield from nodes(sub)


def fix_ids(root: rrb.Container, seed: str) -> rrb.Container:
    """Replace the random view/container ids with ones derived from `seed` and tree position."""
    for n, node in enumerate(nodes(root)):
        node.id = uuid.UUID(bytes=hashlib.sha256(f"{seed}/{n}".encode()).digest()[:16], version=4)
    return root


def default_layout(scene_frames: Sequence[int], replay_model: str | None = None) -> rrb.Container:
    ego = rrb.Spatial2DView(origin=E.EGO, name="Head camera (what the robot saw)", contents=["+ $origin/rgb/**"])
    docs: list[rrb.View] = [
        _text(E.TEXT_STEP, "Step (what the model said)"), _text(E.TEXT_ANSWER, "Raw answer"),
        _text(E.TEXT_PROMPT, "Prompt"), _text(E.TEXT_REASONING, "Reasoning"),
        _text(E.TEXT_SUMMARIZATION, "Summarization"), _text(E.TEXT_RECORD, "Step record"), _text(E.TEXT_TASK, "Task")]
    if replay_model is not None:
        docs[1:1] = [_text(E.TEXT_REPLAY_ANSWER, f"Replay answer ({replay_model})"),
                     _text(E.TEXT_REPLAY_RECORD, "Replay record")]
    world = rrb.Spatial3DView(origin=E.WORLD, name="World (what happened)",
                              contents=["+ $origin/**", f"- {E.EGO_DEPTH}"], overrides={E.TRAJECTORY: _so_far()})
    frames = rrb.Grid(*[rrb.Spatial2DView(origin=E.scene_frame(i), name=f"Image-{i}") for i in scene_frames],
                      name="Scene frames", grid_columns=4)
    depth = rrb.Spatial2DView(origin=E.EGO, name="Depth", contents=["+ $origin/depth"])
    plots = rrb.Vertical(
        rrb.TimeSeriesView(origin=E.SCORES, name="Per-step scores"),
        rrb.TimeSeriesView(origin=E.METRICS, name="Latency & errors", contents=["+ $origin/**", f"- {E.SCORES}/**"]))
    return rrb.Vertical(
        rrb.Horizontal(ego, rrb.Tabs(*docs, active_tab=0), world, column_shares=[2.0, 1.4, 2.2]),
        rrb.Horizontal(frames, depth, plots, column_shares=[2.2, 1.0, 1.6]),
        row_shares=[3.0, 2.0])


def default_blueprint(scene_frames: Sequence[int], replay_model: str | None = None,
                      seed: str = "owmm") -> rrb.Blueprint:
    """The layout with its panels: the time panel open on `step`, the others collapsed;
    view and container ids derived from `seed`."""
    return rrb.Blueprint(fix_ids(default_layout(scene_frames, replay_model), seed),
                         rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
                         rrb.TimePanel(timeline=STEP, state="expanded"), auto_views=False)
