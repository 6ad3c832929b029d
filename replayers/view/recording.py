"""Turn an episode log (and optionally its replay) into a Rerun recording, step by step.

One pass over the log in file order: every layer adds its rows for a step, and after every
`ViewOptions.batch_steps` steps each entity's rows go out as one columnar chunk — bulk
data without holding the log in memory (image entities go out as soon as they hold a few
megabytes, `columns.CHUNK_BYTES`). The chunk order, ids and contents depend only on
the log, the replay and the robot model, so the same inputs give the same recording.
"""

from __future__ import annotations

import gc
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import rerun_bindings as bindings

from owmm_logs import contract
from owmm_logs.errors import CorruptLogError
from owmm_logs.geometry import Intrinsics
from owmm_logs.reader import EpisodeReader
from replayers.view.blueprint import blueprint_chunks, default_blueprint, fix_ids
from replayers.view.camera import CameraLayer
from replayers.view.columns import Chunk, ChunkFactory
from replayers.view.components import any_values, archetype
from replayers.view.context import Layer, StepView, ViewContext
from replayers.view.ids import IdSource, recording_id_for
from replayers.view.overlay import load_replay
from replayers.view.robot import RobotLayer, find_urdf
from replayers.view.scalars import ScalarsLayer
from replayers.view.scene import SceneLayer
from replayers.view.sinks import Recording, Sink
from replayers.view.text import TextLayer
from replayers.view.world import WorldLayer

PROPERTIES = "/__properties"


@dataclass(frozen=True)
class ViewOptions:
    replay: Path | None = None        # a replay run directory (or its replay .mcap)
    urdf: Path | None = None          # the robot model; default: `robot.find_urdf()`
    batch_steps: int = 256            # steps per chunk of each entity


@dataclass
class ViewReport:
    log: Path
    recording_id: str
    steps: int
    replay: Path | None
    missing: dict[str, str] = field(default_factory=dict)   # part → what the log lacked

    def warning(self) -> str | None:
        """The one "not shown" line, or None when everything was there."""
        if not self.missing:
            return None
        parts = "; ".join(f"{part} ({why})" for part, why in self.missing.items())
        return f"{self.log}: not in the log, not shown: {parts}"


def _camera(reader: EpisodeReader) -> Intrinsics | None:
    """The head camera's intrinsics: the first step's, else the episode's ``extra.camera``."""
    if len(reader):
        k = reader.step(0).intrinsics
        if k is not None:
            return k
    cam = reader.episode.extra.get("camera")
    if isinstance(cam, dict):
        try:
            return Intrinsics.from_fov(int(cam["width"]), int(cam["height"]), float(cam.get("hfov_deg", 90.0)))
        except (KeyError, TypeError, ValueError):
            return None
    return None


def _properties(ctx: ViewContext) -> list[Chunk]:
    ep = ctx.episode
    return [ctx.factory.static(PROPERTIES, archetype("RecordingInfo", name=[ep.episode_id])),
            ctx.factory.static(f"{PROPERTIES}/episode", any_values(
                task=ep.task, scene=ep.scene, split=ep.split, seed=ep.seed, source=ep.source, robot=ep.robot))]


def export(log: Path, sink: Sink, options: ViewOptions = ViewOptions(),
           on_step: Callable[[int, int], None] | None = None) -> ViewReport:
    """Send the view of `log` to `sink`; `on_step(done, total)` reports progress."""
    # The export makes many short-lived objects and no cycles worth collecting: the cyclic
    # collector's passes cost it ~8%, so it is paused meanwhile (and restored after).
    collecting = gc.isenabled()
    gc.disable()
    try:
        return _export(Path(log), sink, options, on_step)
    finally:
        if collecting:
            gc.enable()


def _export(log: Path, sink: Sink, options: ViewOptions, on_step: Callable[[int, int], None] | None) -> ViewReport:
    with EpisodeReader(log) as reader:
        replay = load_replay(options.replay, reader.episode.episode_id) if options.replay is not None else None
        layers: list[Layer] = [CameraLayer(), SceneLayer(), WorldLayer(), RobotLayer(find_urdf(options.urdf)),
                               TextLayer(), ScalarsLayer()]
        model = replay.model if replay is not None else None
        ep = reader.episode
        if ep.source == "replay" and model is None:
            # A replay layer viewed on its own is not the source episode's recording.
            rid = f"{ep.extra.get('source_episode', ep.episode_id)}+layer:{ep.extra.get('model', '?')}"
        else:
            rid = recording_id_for(ep.episode_id, model)
        ctx = ViewContext(ChunkFactory(IdSource(rid), reader.time_range_ns[0]), reader.episode, reader.scene_frames,
                          _camera(reader), topics={c.topic: c.type for c in reader.channels()}, replay=replay,
                          episode_messages={contract.MAP: reader.episode_messages(contract.MAP)})
        blueprint = fix_ids(default_blueprint([f.index for f in ctx.scene_frames], model), rid)
        bp_chunks = blueprint_chunks(blueprint, ChunkFactory(IdSource(f"{rid}/blueprint"), 0))
        total = len(reader)
        rec = sink.open(rid, bp_chunks)
        ok, done = False, 0
        try:
            send = _sender(rec)
            send(_properties(ctx))
            for layer in layers:
                send(layer.statics(ctx))
            done = 0
            for step in reader:
                view = StepView(step, replay.steps.get(step.index) if replay is not None else None)
                for layer in layers:
                    layer.add(ctx, view)
                done += 1
                if done % max(1, options.batch_steps) == 0:
                    for layer in layers:
                        send(layer.drain(ctx))
                else:
                    for layer in layers:
                        send(layer.drain_heavy(ctx))
                if on_step is not None:
                    on_step(done, total)
            for layer in layers:
                layer.finish(ctx)
                send(layer.drain(ctx))
            ok = True
        except _DATA_ERRORS as e:    # a damaged message (a flipped bit): one line, nothing saved
            raise CorruptLogError(log, f"step {done}: damaged message ({type(e).__name__}: {e})"[:300]) from None
        finally:
            sink.close(rec, rid, ok)
    return ViewReport(log, rid, done, replay.path if replay is not None else None, ctx.missing)


_DATA_ERRORS = (ValueError, KeyError, TypeError, IndexError)


def _sender(rec: Recording) -> Callable[[Iterable[Chunk]], None]:
    def send(chunks: Iterable[Chunk]) -> None:
        batch = list(chunks)
        if batch:
            bindings.send_chunks(batch, recording=rec)
    return send


def default_output(log: Path) -> Path:
    """``LOG.rrd`` next to the log."""
    return Path(log).with_suffix(".rrd")
