"""Pass 2: fetch the planned frames from the bag and write the episode log.

The log is written through `EpisodeWriter`: preamble (static tf, the map, scene frames),
then one step per planned frame with its RGB (PNG, or the recorded JPEG/PNG bytes),
depth (16UC1 mm or 32FC1 m), camera info, the tf tree at the image stamp, the nearest
joint state and — for agent steps — the robot's request, response and action.

Log times are the bag's times. Paired messages keep their own header stamps; a message
whose stamp falls at or before the previous step's end (two steps sharing a depth image,
say) is logged just after that end, so steps never overlap.
"""

from __future__ import annotations

import copy
import os
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from owmm_logs import contract, rosmsg
from owmm_logs.digest import dumps, sha256_hex
from owmm_logs.episode import EpisodeInfo
from owmm_logs.writer import EpisodeWriter
from recorders.rosbag import images
from recorders.rosbag.bag import Bag, header_of
from recorders.rosbag.index import BagIndex, FrameRef, parse_json
from recorders.rosbag.messages import OCCUPANCY_GRID, occupancy_grid
from recorders.rosbag.plan import FramePlan, Plan, StepPlan

MAP_TOPIC = contract.MAP
KEYFRAME_OUTCOME = "keyframe"
# PNG encoding releases the GIL: a small pool keeps the cores busy while the bag is read.
_WORKERS = max(1, min(4, os.cpu_count() or 1))
_LOOKAHEAD = 2 * _WORKERS


@dataclass
class WriteStats:
    steps: int = 0
    scene_frames: int = 0
    skipped_frames: int = 0                  # chosen RGB frames that did not decode
    depth_missing: int = 0                   # steps written without depth
    request_images_differ: int = 0           # agent request images not reproduced byte for byte
    warnings: list[str] = field(default_factory=list)


def fetch(bag: Bag, ref: FrameRef) -> Any:
    """The message `ref` points at, decoded with the bag's definitions (ValueError if not)."""
    for _conn, t, raw in bag.messages([ref.conn], ref.log_time, ref.log_time + 1):
        try:
            stamp, _ = header_of(raw, bag.ros1)
        except ValueError:
            continue
        if (stamp or t) == ref.stamp_ns:
            return bag.deserialize(raw, ref.conn.msgtype)
    raise ValueError(f"{ref.conn.topic}: the frame at {ref.log_time} ns is gone")


@dataclass
class _Decoded:
    rgb: tuple[bytes, str] | None = None
    rgb_error: str | None = None
    depth: np.ndarray | None = None
    depth_error: str | None = None


def _load(bag: Bag, ref: FrameRef) -> Any:
    try:
        return fetch(bag, ref)
    except ValueError as e:
        return e


def _decode(rgb_type: str, rgb: Any, depth_type: str, depth: Any) -> _Decoded:
    """Runs in the pool: PNG-encode the RGB frame, decode the depth image. A message that
    could not be loaded arrives as its ValueError and is reported like a decoding failure."""
    out = _Decoded()
    out.rgb, out.rgb_error = _attempt(images.rgb_frame, rgb, rgb_type)
    if depth is not None:
        out.depth, out.depth_error = _attempt(images.depth_frame, depth, depth_type)
    return out


def _attempt(fn: Any, msg: Any, msgtype: str) -> tuple[Any, str | None]:
    if isinstance(msg, ValueError):
        return None, str(msg)
    try:
        return fn(msg, msgtype), None
    except ValueError as e:
        return None, str(e)


class _LogWriter:
    def __init__(self, bag: Bag, ix: BagIndex, plan: Plan, w: EpisodeWriter, pool: ThreadPoolExecutor) -> None:
        self.bag, self.ix, self.plan, self.w, self.pool = bag, ix, plan, w, pool
        self.stats = WriteStats()
        self.prev_end = -1
        self.scene_stamps: dict[int, tuple[int, str]] = {}    # index → (log time, sha256)

    def _after(self, t: int) -> int:
        return max(int(t), self.prev_end + 1)

    # --- preamble -----------------------------------------------------------------
    def preamble(self, advance: Callable[[int], None]) -> None:
        w, plan = self.w, self.plan
        if self.ix.robot_description is not None:      # the bag's own model, not the default one
            w.add_robot_description(self.ix.robot_description)
        if plan.static:
            w.add_static_transforms(self.bag.start_ns, plan.static)
        if self.ix.grid is not None:
            stamp, msg = self.ix.grid
            w.register_topic(MAP_TOPIC, OCCUPANCY_GRID, latched=True)
            w.copy_messages([(MAP_TOPIC, stamp, bytes(rosmsg.serialize(occupancy_grid(msg, stamp), OCCUPANCY_GRID)))])
        if plan.robot_frames:
            for f in plan.robot_frames:
                if f.pose is None:
                    self.stats.warnings.append(f"recorded scene frame {f.index} has no pose: left out")
                else:
                    w.add_scene_frame(f.index, f.data, f.format, f.pose, f.stamp_ns)
                    self.scene_stamps[f.index] = (f.stamp_ns, sha256_hex(f.data))
                    self.stats.scene_frames += 1
                advance(1)
            return
        frames = self._decoded(plan.tour_frames, with_depth=False)
        for fp, dec in zip(plan.tour_frames, frames):
            assert fp.pose is not None
            i = self.stats.scene_frames + 1       # Image-1 … Image-N stay consecutive
            if dec.rgb is None:
                self.stats.warnings.append(f"the tour frame at {fp.stamp_ns} ns does not decode "
                                           f"({dec.rgb_error}): not a scene frame")
            else:
                data, fmt = dec.rgb
                w.add_scene_frame(i, data, fmt, fp.pose, fp.stamp_ns)
                self.scene_stamps[i] = (fp.stamp_ns, sha256_hex(data))
                self.stats.scene_frames += 1
            advance(1)

    def _decoded(self, frames: Sequence[FramePlan], with_depth: bool = True) -> Iterator[_Decoded]:
        """The frames' images decoded, in order: read from the bag here (the reader is not
        thread-safe), encoded / decoded by the pool, a few frames ahead."""
        assert self.ix.rgb is not None, "make_plan refuses a bag without a camera stream"
        rgb_type = self.ix.rgb.msgtype
        depth_type = self.ix.depth.msgtype if self.ix.depth is not None else ""
        pending: deque[Future[_Decoded]] = deque()
        for fp in frames:
            rgb = _load(self.bag, fp.rgb)
            depth = _load(self.bag, fp.depth) if with_depth and fp.depth is not None else None
            pending.append(self.pool.submit(_decode, rgb_type, rgb, depth_type, depth))
            if len(pending) >= _LOOKAHEAD:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()

    # --- steps --------------------------------------------------------------------
    def step(self, sp: StepPlan, dec: _Decoded) -> None:
        fp = sp.frame
        if dec.rgb is None:
            self.stats.skipped_frames += 1
            self.stats.warnings.append(f"{fp.rgb.conn.topic} frame at {fp.stamp_ns} ns does not decode "
                                       f"({dec.rgb_error}): no step made of it")
            return
        data, fmt = dec.rgb
        depth = dec.depth
        if dec.depth_error is not None and fp.depth is not None:
            self.stats.warnings.append(f"{fp.depth.conn.topic} image at {fp.depth.stamp_ns} ns does not "
                                       f"decode ({dec.depth_error}): step without depth")
        if depth is None:
            self.stats.depth_missing += 1

        msgs: list[tuple[str, int, Any]] = []      # (topic, log time, message or text)
        t_rgb = self._after(fp.stamp_ns)
        msgs.append((contract.RGB, t_rgb, rosmsg.compressed_image(fp.stamp_ns, fp.frame_id, fmt, data)))
        if depth is not None and fp.depth is not None:
            msgs.append((contract.DEPTH, self._after(fp.depth.stamp_ns),
                         rosmsg.depth_image(fp.depth.stamp_ns, fp.depth.frame_id or fp.frame_id, depth)))
        if fp.info is not None:
            stamp, model = fp.info
            msgs.append((contract.CAMERA_INFO, self._after(stamp), model.to_msg(stamp)))
        if fp.transforms:
            msgs.append((contract.TF, t_rgb, rosmsg.tf_message(fp.stamp_ns, fp.transforms)))
        if fp.joints is not None:
            msgs.append((contract.JOINT_STATES, self._after(fp.joints.stamp_ns), fp.joints.to_msg()))
        recorded = self._agent_messages(sp, t_rgb, sha256_hex(data), msgs)

        start = min(t for _, t, _ in msgs)
        end = max(t for _, t, _ in msgs)
        with self.w.begin_step(start) as s:
            for topic, t, m in msgs:
                s.write(topic, t, m)
            s.end(end, **self._record(sp, fp, recorded))
        self.prev_end = end
        self.stats.steps += 1

    def _agent_messages(self, sp: StepPlan, t_rgb: int, rgb_sha: str,
                        msgs: list[tuple[str, int, Any]]) -> dict[str, Any] | None:
        if not sp.agent:
            return None
        topics = {"request": contract.REQUEST, "response": contract.RESPONSE, "action": contract.ACTION}
        for role, topic in topics.items():
            if role not in sp.agent:
                continue
            t, text = sp.agent[role]
            if role == "request":
                text = self._rewrite_request(text, t_rgb, rgb_sha)
            msgs.append((topic, self._after(t), text))
        return parse_json(sp.agent["step"][1]) if "step" in sp.agent else {}

    def _rewrite_request(self, text: str, t_rgb: int, rgb_sha: str) -> str:
        """Point the request's image references at the log's topics and times (digests are
        kept: they say what the model was sent, and `owmm check` compares them)."""
        rec = parse_json(text)
        if rec is None or not isinstance(rec.get("images"), list):
            return text
        rec = copy.deepcopy(rec)
        differ = False
        for im in rec["images"]:
            if not isinstance(im, dict):
                continue
            if im.get("role") == "scene" and isinstance(im.get("index"), int) and im["index"] in self.scene_stamps:
                stamp, sha = self.scene_stamps[im["index"]]
                im["topic"], im["stamp_ns"] = contract.SCENE_IMAGES, stamp
            elif im.get("role") == "ego":
                im["topic"], im["stamp_ns"], sha = contract.RGB, t_rgb, rgb_sha
            else:
                continue
            differ |= im.get("sha256") != sha
        if differ:
            self.stats.request_images_differ += 1
        return dumps(rec)

    def _record(self, sp: StepPlan, fp: FramePlan, recorded: dict[str, Any] | None) -> dict[str, Any]:
        gt = sp.label.to_json() if sp.label is not None else None
        out: dict[str, Any] = {"sync": fp.sync()}
        if recorded is None:
            out.update(model=None, latency_s=None, outcome=KEYFRAME_OUTCOME, ground_truth=gt)
            return out
        if gt is None and isinstance(recorded.get("ground_truth"), dict):
            gt = recorded["ground_truth"]
        out.update(model=recorded.get("model"), latency_s=recorded.get("latency_s"),
                   outcome=recorded.get("outcome") or "ok", ground_truth=gt)
        rest = {k: v for k, v in recorded.items()
                if k not in contract.STEP_RECORD_KEYS and k not in ("sync", "recorded")}
        if rest:
            out["recorded"] = rest
        return out


def write_log(path: Path, info: EpisodeInfo, bag: Bag, ix: BagIndex, plan: Plan,
              advance: Callable[[int], None], result_extra: dict[str, Any]) -> WriteStats:
    """Write the planned log to `path`; `advance(1)` per scene frame and step."""
    with EpisodeWriter(path, info) as w, ThreadPoolExecutor(_WORKERS) as pool:
        lw = _LogWriter(bag, ix, plan, w, pool)
        lw.preamble(advance)
        for sp, dec in zip(plan.steps, lw._decoded([sp.frame for sp in plan.steps])):
            lw.step(sp, dec)
            advance(1)
        st = lw.stats
        w.set_result("converted", reason=f"converted from {bag.kind}; the episode outcome is not recorded",
                     **result_extra, steps_written=st.steps, scene_frames=st.scene_frames,
                     skipped_frames=st.skipped_frames, depth_missing=st.depth_missing,
                     request_images_differ=st.request_images_differ)
    return lw.stats
