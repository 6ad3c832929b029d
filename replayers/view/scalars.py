"""Plots: the logged model latency and the per-step scores of the logged and replayed answers.

The logged answer is scored here against the step's ground truth with the project's one
metric implementation (`owmm_logs.metrics.score_step`): decision (0/1), retrieval (0/1, on
frame searches) and affordance grounding (0–1, on box actions). A replay brings its own
per-step scores (its ``owmm.replay_step/1`` records); every numeric one is plotted. Scores
in 0–1 (`SCORE_NAMES`, and every yes/no) go under `entities.SCORES`, distances (box centre
offset in 0–1000 units, target error in m) under `entities.ERRORS`, so that no plot mixes
scales. A step without a value has no row: the plot shows a gap, not a made-up zero.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import rerun as rr

from owmm_logs import contract
from owmm_logs.agent.parse import Action
from owmm_logs.metrics import score_step
from replayers.view import entities as E
from replayers.view.columns import Chunk, Timelines
from replayers.view.context import LOGGED, REPLAYED, Layer, StepView, ViewContext

LATENCY_COLOUR = (120, 120, 255)
SCORE_NAMES = ("decision", "retrieval", "grounding", "iou")


def numeric_scores(scores: Mapping[str, Any] | None) -> dict[str, tuple[float, bool]]:
    """The numeric and yes/no entries of a scores dict: name → (value, is a 0–1 score)."""
    out: dict[str, tuple[float, bool]] = {}
    for k, v in (scores or {}).items():
        if isinstance(v, bool):
            out[k] = (float(v), True)
        elif isinstance(v, (int, float)):
            out[k] = (float(v), k in SCORE_NAMES)
    return out


def logged_scores(view: StepView) -> dict[str, tuple[float, bool]]:
    gt, action = view.step.ground_truth, view.step.action
    if gt is None:
        return {}
    predicted = Action.from_json(action) if action else Action(valid=False, error="no answer")
    return numeric_scores(score_step(predicted, gt).to_json())


class ScalarsLayer(Layer):
    def __init__(self) -> None:
        super().__init__()
        self.styled: set[str] = set()
        self.styles: dict[str, tuple[str, tuple[int, int, int]]] = {}

    def _value(self, path: str, view: StepView, t: int, value: float, name: str,
               colour: tuple[int, int, int]) -> None:
        self.styles.setdefault(path, (name, colour))
        self.serie(path, rr.Scalars).add(view.index, t, 1, scalars=[value])

    def add(self, ctx: ViewContext, view: StepView) -> None:
        t = view.stamp_of(contract.ACTION)
        latency = view.step.record.get("latency_s")
        if "latency_s" in view.step.record and latency is None:
            self.unmeasured = True     # the oracle or a cassette: no model time to plot
        if isinstance(latency, (int, float)) and not isinstance(latency, bool):
            self._value(E.LATENCY, view, t, float(latency), "latency (s)", LATENCY_COLOUR)
        for k, (v, is_score) in logged_scores(view).items():
            self._value(E.metric("logged", k, is_score), view, t, v, f"logged {k}", LOGGED)
        if view.replay is not None:
            model = view.replay.model
            for k, (v, is_score) in numeric_scores((view.replay.record or {}).get("scores")).items():
                self._value(E.metric("replay", k, is_score), view, t, v, f"{model} {k}", REPLAYED)

    def drain(self, ctx: ViewContext) -> Iterable[Chunk]:
        for path, (name, colour) in self.styles.items():
            if path not in self.styled:
                self.styled.add(path)
                yield Timelines.static(path, rr.SeriesLines(names=[name], colors=[colour]))
        yield from super().drain(ctx)

    def finish(self, ctx: ViewContext) -> None:
        if E.LATENCY not in self.styles and not getattr(self, "unmeasured", False):
            ctx.miss("model latency", f"latency_s in the {contract.STEP} records")
        if not any(p.startswith(f"{E.SCORES}/logged/") for p in self.styles):
            ctx.miss("per-step scores", f"ground truth in the {contract.STEP} records")
