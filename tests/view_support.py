"""Helpers for the `owmm view` tests: verify an .rrd with `rerun rrd verify` and read it back
with rerun-sdk's own reader, and write the logs the viewer must cope with (a replay layer, a
sensor-only rosbag-like log).

No tests here; the test_view_* modules import from this one.
"""

from __future__ import annotations

import subprocess
import sys
import warnings
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
from rerun.chunk import RrdReader

from owmm_logs import contract
from owmm_logs.episode import EpisodeInfo
from owmm_logs.geometry import Intrinsics, Transform, planar_pose
from owmm_logs.reader import EpisodeReader
from owmm_logs.writer import EpisodeWriter

RERUN = Path(sys.executable).parent / "rerun"


@dataclass
class Rows:
    """Every row logged to one entity, across its chunks."""
    archetypes: set[str] = field(default_factory=set)
    batches: list[pa.RecordBatch] = field(default_factory=list)
    static: list[pa.RecordBatch] = field(default_factory=list)

    def column(self, name: str, static: bool = False) -> list[Any]:
        """The values of column `name` (a component "Archetype:field" or a timeline) over all rows."""
        out: list[Any] = []
        for b in (self.static if static else self.batches):
            if name in b.schema.names:
                out += b.column(name).to_pylist()
        return out

    def rows_on(self, timeline: str, component: str | None = None) -> list[tuple[int, Any]]:
        """(time, value) of the temporal rows on `timeline` (that carry `component`), in time order."""
        out = []
        for b in self.batches:
            if timeline not in b.schema.names or (component is not None and component not in b.schema.names):
                continue
            times = b.column(timeline).cast(pa.int64()).to_pylist()
            values = b.column(component).to_pylist() if component is not None else [None] * len(times)
            out += list(zip(times, values, strict=True))
        return sorted(out, key=lambda tv: tv[0])


@dataclass
class Recording:
    application_id: str
    recording_id: str
    entities: dict[str, Rows]
    blueprint_entities: set[str]
    timelines: set[str]

    def __getitem__(self, path: str) -> Rows:
        return self.entities[path]


def rrd_verify(path: Path) -> None:
    """`rerun rrd verify` passes on `path` (a footer, and every chunk readable)."""
    proc = subprocess.run([str(RERUN), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, f"{path}: rerun rrd verify failed: {proc.stdout}{proc.stderr}"


def read_rrd(path: Path, ours: bool = True) -> Recording:
    """The recording (and blueprint) of an .rrd, as rerun-sdk reads it.

    A file `owmm view` wrote (`ours`) must pass `rerun rrd verify` and is read through its
    footer (`RrdReader.store()` refuses a file without one). A file rerun's viewer saved
    from a live stream (`ours` False) has no footer (the viewer writes none) and is read
    as a stream."""
    if ours:
        rrd_verify(path)
        reader = RrdReader(path)
    else:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="RRD file has no footer")
            reader = RrdReader(path)
    [rec] = reader.recordings()
    entities: dict[str, Rows] = defaultdict(Rows)
    timelines: set[str] = set()
    for chunk in (reader.store(store=rec).stream() if ours else reader.stream(store=rec)):
        rb = chunk.to_record_batch()
        rows = entities[chunk.entity_path]
        for f in rb.schema:
            md = f.metadata or {}
            if md.get(b"rerun:archetype"):
                rows.archetypes.add(md[b"rerun:archetype"].decode().rsplit(".", 1)[-1])
        (rows.static if chunk.is_static else rows.batches).append(rb)
        timelines |= set(chunk.timeline_names)
    blueprints = reader.blueprints()
    bp_entities = {c.entity_path for bp in blueprints for c in reader.stream(store=bp)}
    return Recording(rec.application_id, rec.recording_id, dict(entities), bp_entities, timelines)


def content(rec: Recording) -> dict[str, list[str]]:
    """Every row of every entity, ids left out and in a canonical order: what a recording
    shows, however it is chunked."""
    out: dict[str, list[str]] = {}
    for path, rows in rec.entities.items():
        lines = []
        for static, batches in ((True, rows.static), (False, rows.batches)):
            for b in batches:
                names = sorted(n for n in b.schema.names if n != "rerun.controls.RowId")
                for r in b.select(names).to_pylist():
                    lines.append(repr((static, sorted(r.items()))))
        out[path] = sorted(lines)
    return out


def owmm_in_process(capsys: Any, *argv: str) -> tuple[int, str, str]:
    """Run the real `owmm` entry point in this process: (exit code, stdout, stderr)."""
    import pytest

    from owmm_cli.main import main
    with pytest.raises(SystemExit) as e:
        main(list(argv))
    out, err = capsys.readouterr()
    return int(e.value.code or 0), out, err


def rrd_compare(a: Path, b: Path) -> subprocess.CompletedProcess[str]:
    """rerun's own semantic comparison of two .rrd files."""
    return subprocess.run([str(RERUN), "rrd", "compare", str(a), str(b)], capture_output=True, text=True,
                          timeout=120)


def lengths(values: list[Any]) -> list[int]:
    """Instances per row of a component column (0 where the row clears the entity)."""
    return [len(v) if v is not None else 0 for v in values]


def write_layer_from_log(log: Path, run_dir: Path, model: str = "fake-vlm", shift: float = 60.0) -> Path:
    """A replay layer of `log` through the replayer's own writer, with every box moved right
    by `shift` (0–1000 units) and every retrieved frame changed, as a different model would."""
    from replayers.replay.layer import write_layer
    from replayers.replay.rundir import RunDir, episode_key

    records = []
    with EpisodeReader(log) as r:
        episode = r.episode
        n_frames = len(r.scene_frames)
        for step in r:
            action = dict(step.action or {})
            if action.get("box") is not None:
                x1, y1, x2, y2 = action["box"]
                action["box"] = [min(1000.0, x1 + shift), y1, min(1000.0, x2 + shift), y2]
            if action.get("frame") is not None:
                action["frame"] = action["frame"] % n_frames + 1
            scores = {"decision": True, "retrieval": None if action.get("frame") is None else False,
                      "grounding": 0.9 if action.get("box") is not None else None, "grounding_kind": None,
                      "distance": shift if action.get("box") is not None else None, "target_error_m": None}
            records.append({"schema": "owmm.replay_record/1", "episode_id": episode.episode_id, "step": step.index,
                            "log": str(log), "start_ns": step.start_ns, "end_ns": step.end_ns,
                            "action_ns": step.topic_messages(contract.ACTION)[0].log_time, "status": "ok",
                            "error": None, "model": model, "answer": {"text": f"answer of {model} at {step.index}"},
                            "action": action, "ground_truth": step.record.get("ground_truth"), "scores": scores,
                            "diff": {"action_changed": False, "box_center_moved": shift}})
    path = RunDir(run_dir).layer(episode_key(episode.episode_id))
    return write_layer(path, episode, str(log), model, records)


def write_sensor_log(path: Path, steps: int = 4, with_map: bool = False, extra: dict[str, Any] | None = None) -> Path:
    """A log with only what a converted robot rosbag has: RGB, depth, camera info, tf and
    step records — no agent topics, joint states or scene frames — stamped in epoch time."""
    t0 = 1_700_000_000 * 1_000_000_000
    k = Intrinsics.from_fov(64, 48, 60.0)
    info = EpisodeInfo(episode_id="bag-0001", task="(converted rosbag)", scene="lab", source="rosbag",
                       extra=extra or {})
    import cv2
    with EpisodeWriter(path, info) as w:
        if with_map:
            w.register_topic("/map", "nav_msgs/msg/OccupancyGrid", latched=True)
        for i in range(steps):
            t = t0 + i * 1_000_000_000
            ok, png = cv2.imencode(".png", np.full((48, 64, 3), 40 * i, np.uint8))
            assert ok
            with w.begin_step(t) as s:
                s.camera(t, png.tobytes(), "png", np.full((48, 64), 1500 + i, np.uint16), k)
                s.tf(t, [Transform(contract.MAP_FRAME, contract.BASE_FRAME, planar_pose(0.5 * i, 0.0, 0.0)),
                         Transform(contract.BASE_FRAME, contract.CAMERA_FRAME, np.eye(4))])
                if with_map and i == 0:
                    s.write("/map", t, _occupancy(t))
                s.end(t + 500_000_000, outcome="keyframe")
    return path


def _occupancy(stamp_ns: int) -> Any:
    from owmm_logs import rosmsg
    T = rosmsg.typestore().types
    grid = np.full((20, 30), -1, np.int8)
    grid[2:18, 2:28] = 0
    grid[8:12, 10:20] = 100
    origin = rosmsg.pose_msg(planar_pose(-1.0, -0.5, 0.0))
    meta = T["nav_msgs/msg/MapMetaData"](map_load_time=rosmsg.to_time(stamp_ns), resolution=0.1, width=30,
                                         height=20, origin=origin)
    return T["nav_msgs/msg/OccupancyGrid"](header=rosmsg.header(stamp_ns, contract.MAP_FRAME), info=meta,
                                            data=grid.reshape(-1))
