"""The 3D world: occupancy map, task object and receptacles, the base's trajectory, the
planned base path and the 3D targets (logged, ground truth, replayed).

Sources beyond the contract topics, documented for recorders that want them shown:

* occupancy map: the first message on `OCCUPANCY_TOPIC` (``/map``,
  nav_msgs/msg/OccupancyGrid, the ROS convention: 0 free, 100 occupied, -1 unknown);
* task positions: the episode metadata's ``extra`` keys in `TASK_POSITION_KEYS`, each a
  3-vector in the map frame, labelled by ``extra["object"]``, ``extra["source_receptacle"]``
  and ``extra["goal_receptacle"]``.

The trajectory is drawn per step (the base's motion from the step's view to its end) on
`entities.TRAJECTORY`; the default blueprint shows that entity over all past steps, so the
3D view draws the trajectory so far.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import rerun as rr

from owmm_logs import contract, rosmsg
from replayers.view import entities as E
from replayers.view.columns import Chunk, Timelines
from replayers.view.context import LOGGED, REPLAYED, TRUTH, Layer, StepView, ViewContext

OCCUPANCY_TOPIC = contract.MAP
OCCUPANCY_TYPE = "nav_msgs/msg/OccupancyGrid"
TASK_POSITION_KEYS = {"object": ("object_position", "object"),
                      "source": ("source_position", "source_receptacle"),
                      "goal": ("goal_position", "goal_receptacle")}
"""point name → (extra key of its map position, extra key of its label)."""

TRAJECTORY_COLOUR = (70, 150, 255)
PATH_COLOUR = (0, 200, 220)
_TASK_COLOURS = {"object": (255, 120, 0), "source": (160, 110, 60), "goal": (40, 210, 80)}


def _vec3(value: Any) -> list[float] | None:
    if isinstance(value, Sequence) and not isinstance(value, str) and len(value) == 3:
        try:
            v = [float(x) for x in value]
        except (TypeError, ValueError):
            return None
        return v if all(np.isfinite(v)) else None
    return None


def occupancy_grid(msg: Any) -> rr.GridMap:
    """A nav_msgs/OccupancyGrid as a Rerun GridMap (cell (0, 0) at the origin pose)."""
    info = msg.info
    data = np.asarray(msg.data, dtype=np.int8).view(np.uint8)
    o, q = info.origin, info.origin.orientation
    return rr.GridMap(data=data.tobytes(),
                      format=rr.components.ImageFormat(width=int(info.width), height=int(info.height),
                                                       color_model="L", channel_datatype="U8"),
                      cell_size=float(info.resolution), translation=[o.position.x, o.position.y, o.position.z],
                      quaternion=rr.Quaternion(xyzw=[q.x, q.y, q.z, q.w]), colormap="RvizMap")


class WorldLayer(Layer):
    def __init__(self) -> None:
        super().__init__()
        self.occupancy: Chunk | None = None     # made on the step carrying the map, sent by the next drain
        self.last_base: list[float] | None = None
        self.seen: set[str] = set()

    def statics(self, ctx: ViewContext) -> Iterable[Chunk]:
        yield Timelines.static(E.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP)
        extra = ctx.episode.extra
        for name, (pos_key, label_key) in TASK_POSITION_KEYS.items():
            p = _vec3(extra.get(pos_key))
            if p is not None:
                self.seen.add("task")
                label = str(extra.get(label_key) or name)
                yield Timelines.static(E.task_point(name), rr.Points3D(
                    positions=[p], radii=[0.08], colors=[_TASK_COLOURS[name]], labels=[f"{name}: {label}"]))

    def _point(self, path: str, view: StepView, t: int, p: Sequence[float] | None,
               colour: tuple[int, int, int]) -> None:
        s = self.serie(path, rr.Points3D, fields=("positions", "colors", "radii"))
        if p is None:
            s.clear(view.index, t)
        else:
            s.add(view.index, t, 1, positions=[[float(v) for v in p]], colors=[colour], radii=[0.06])

    def _strip(self, path: str, view: StepView, t: int, points: list[list[float]],
               colour: tuple[int, int, int], radius: float) -> None:
        s = self.serie(path, rr.LineStrips3D, fields=("strips", "colors", "radii"))
        if len(points) < 2:
            s.clear(view.index, t)
        else:
            s.add(view.index, t, 1, strips=[points], colors=[colour], radii=[radius])

    def add(self, ctx: ViewContext, view: StepView) -> None:
        step = view.step
        if "occupancy" not in self.seen and ctx.topics.get(OCCUPANCY_TOPIC) == OCCUPANCY_TYPE:
            for m in (ctx.episode_messages.get(OCCUPANCY_TOPIC) or step.topic_messages(OCCUPANCY_TOPIC))[:1]:
                self.occupancy = Timelines.static(E.OCCUPANCY, occupancy_grid(
                    rosmsg.deserialize(m.data, OCCUPANCY_TYPE)))
                self.seen.add("occupancy")

        samples = [pose[:3, 3].tolist() for _t, pose in view.base_samples]
        if samples:
            self.seen.add("trajectory")
        strip = ([self.last_base] if self.last_base is not None else []) + samples
        self._strip(E.TRAJECTORY, view, view.view_ns, strip, TRAJECTORY_COLOUR, 0.03)
        if samples:
            self.last_base = samples[-1]

        t_path = view.stamp_of(contract.PATH)
        self._strip(E.BASE_PATH, view, t_path, self._path(step, t_path), PATH_COLOUR, 0.02)

        t = view.stamp_of(contract.ACTION)
        target = step.target or _valid_point(step.action)
        self._point(E.TARGET, view, t, target, LOGGED)
        gt = step.ground_truth
        self._point(E.TRUTH_TARGET, view, t, gt.point if gt is not None else None, TRUTH)
        if ctx.replay is not None:
            r = view.replay
            self._point(E.REPLAY_TARGET, view, t, (r.target or _valid_point(r.action)) if r else None, REPLAYED)

    def _path(self, step: Any, stamp: int) -> list[list[float]]:
        msgs = step.topic_messages(contract.PATH)
        if not msgs:
            return []
        self.seen.add("path")
        msg = rosmsg.deserialize(msgs[0].data, contract.TOPICS[contract.PATH].type)
        frame = msg.header.frame_id or contract.MAP_FRAME
        if frame == contract.MAP_FRAME:
            return [[float(p.pose.position.x), float(p.pose.position.y), float(p.pose.position.z)] for p in msg.poses]
        t_map = step.tf.lookup(contract.MAP_FRAME, frame, stamp)
        if t_map is None:
            return []
        return [(t_map @ rosmsg.matrix_of_pose(p.pose))[:3, 3].tolist() for p in msg.poses]

    def drain(self, ctx: ViewContext) -> Iterable[Chunk]:
        if self.occupancy is not None:
            yield self.occupancy
            self.occupancy = None
        yield from super().drain(ctx)

    def finish(self, ctx: ViewContext) -> None:
        if "occupancy" not in self.seen:
            ctx.miss("occupancy map", f"{OCCUPANCY_TOPIC} ({OCCUPANCY_TYPE})")
        if "task" not in self.seen:
            ctx.miss("object/goal positions", "episode extra " + "/".join(k for k, _ in TASK_POSITION_KEYS.values()))
        if "trajectory" not in self.seen:
            ctx.miss("robot trajectory", f"{contract.TF} {contract.MAP_FRAME}→{contract.BASE_FRAME}")
        if "path" not in self.seen:
            ctx.miss("planned base path", contract.PATH)


def _valid_point(action: Mapping[str, Any] | None) -> list[float] | None:
    target = action.get("target") if action else None
    if isinstance(target, Mapping) and target.get("valid"):
        return _vec3(target.get("point"))
    return None
