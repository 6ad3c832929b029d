"""Turn an episode log (and optionally its replay) into a Rerun recording, step by step.

One pass over the log in file order: every layer adds its rows for a step, and after every
`ViewOptions.batch_steps` steps each entity's rows go out as columns (``rr.send_columns``)
— bulk data without holding the log in memory (image entities go out as soon as they hold
a few megabytes, `columns.CHUNK_BYTES`, and the sink is flushed after every few dozen
megabytes so that the recording stream's queue stays short). The recording's content
depends only on the log, the replay and the robot model, so two exports of one log
compare equal (`rerun rrd compare`).
"""

from __future__ import annotations

import gc
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa
import rerun as rr

from owmm_logs import contract
from owmm_logs.errors import CorruptLogError
from owmm_logs.geometry import Intrinsics
from owmm_logs.reader import EpisodeReader
from replayers.view.blueprint import default_blueprint
from replayers.view.camera import CameraLayer
from replayers.view.columns import Chunk, Timelines
from replayers.view.context import Layer, StepView, ViewContext
from replayers.view.ids import recording_id_for
from replayers.view.overlay import load_replay
from replayers.view.robot import RobotLayer, find_urdf
from replayers.view.scalars import ScalarsLayer
from replayers.view.scene import SceneLayer
from replayers.view.sinks import Sink
from replayers.view.text import TextLayer
from replayers.view.world import WorldLayer

FLUSH_BYTES = 32 * 1024 * 1024
"""Image bytes sent between two flushes of the sink: the recording stream encodes and
writes on its own thread, and a producer faster than the disk would otherwise queue the
log in memory."""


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


def _properties(rec: rr.RecordingStream, ctx: ViewContext) -> None:
    """The recording's name and the episode's facts, as recording properties."""
    ep = ctx.episode
    rec.send_recording_name(ep.episode_id)
    rec.send_property("episode", rr.AnyValues(task=ep.task, scene=ep.scene, split=ep.split, seed=ep.seed,
                                              source=ep.source, robot=ep.robot))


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
        ctx = ViewContext(Timelines(reader.time_range_ns[0]), reader.episode, reader.scene_frames,
                          _camera(reader), topics={c.topic: c.type for c in reader.channels()}, replay=replay,
                          episode_messages={contract.MAP: reader.episode_messages(contract.MAP)})
        blueprint = default_blueprint([f.index for f in ctx.scene_frames], model, seed=rid)
        total = len(reader)
        rec = sink.open(rid, blueprint)
        ok, done, failure = False, 0, None
        try:
            send = _Sender(rec)
            _properties(rec, ctx)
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
            send.flush()
            ok = True
        except _SinkFailed as e:     # the destination failed (a full disk): the sink says so
            failure = e.error
        except _DATA_ERRORS as e:    # a damaged message (a flipped bit): one line, nothing saved
            raise CorruptLogError(log, f"step {done}: damaged message ({type(e).__name__}: {e})"[:300]) from None
        finally:
            sink.close(rec, rid, ok, failure)
    return ViewReport(log, rid, done, replay.path if replay is not None else None, ctx.missing)


_DATA_ERRORS = (ValueError, KeyError, TypeError, IndexError)


class _SinkFailed(Exception):
    """The recording stream's destination failed (the SDK raises a RuntimeError on flush)."""

    def __init__(self, error: BaseException) -> None:
        super().__init__(str(error))
        self.error = error


class _Sender:
    """Sends chunks to the recording, flushing it after every `FLUSH_BYTES` of images."""

    def __init__(self, rec: rr.RecordingStream) -> None:
        self.rec = rec
        self.pending = 0

    def __call__(self, chunks: Iterable[Chunk]) -> None:
        for chunk in chunks:
            chunk.send(self.rec)
            self.pending += chunk.nbytes
        if self.pending >= FLUSH_BYTES:
            self.flush()

    def flush(self) -> None:
        try:
            self.rec.flush()
        except RuntimeError as e:
            raise _SinkFailed(e) from None
        self.pending = 0
        # The images sent so far are written, and their buffers (`columns.blob_array`)
        # back in Arrow's pool, which keeps freed memory for reuse: handing it back at each
        # flush keeps the peak flat from run to run (233–238 MB on a 1 GB log, where it
        # ranged 247–283 MB without), and the next batch still reuses most of it.
        pa.default_memory_pool().release_unused()


def default_output(log: Path) -> Path:
    """``LOG.rrd`` next to the log."""
    return Path(log).with_suffix(".rrd")
