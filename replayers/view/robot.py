"""The robot in 3D: our Fetch URDF through Rerun's URDF support, posed from the log.

* The model's visual geometry comes from Rerun's URDF loader (its chunks, with our
  entity paths and ids); it lives in named transform frames ``fetch/<link>``.
* ``fetch/base_link`` hangs off the implicit frame of `entities.ROBOT`, whose Transform3D
  is the base pose in the map from the log's tf (at every tf sample, and at the view).
* The movable joints' transforms (link frame to link frame) go on `entities.ROBOT_JOINTS`,
  one row per joint and joint-state sample, as rerun's own ROS importer writes /tf; fixed
  joints are static. Joints the log does not name stay at 0.
* The planned arm trajectory is drawn as the gripper's path in the map (`kinematics`).

The model file is `owmm_logs.data.FETCH_URDF` (or `--urdf PATH`); without one the robot is
skipped with the one warning line.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
from rerun.urdf import UrdfTree

from owmm_logs import contract
from owmm_logs.data import FETCH_URDF
from owmm_logs.episode import JointSample
from replayers.view import entities as E
from replayers.view.camera import pose_fields
from replayers.view.columns import Chunk, Timelines
from replayers.view.context import Layer, StepView, ViewContext
from replayers.view.errors import ViewError
from replayers.view.kinematics import Chain, JointModel, joint_transforms

URDF_CANDIDATES = (FETCH_URDF,)
FRAME_PREFIX = "fetch/"
ARM_COLOUR = (255, 90, 40)


def find_urdf(override: Path | None = None) -> Path | None:
    """The robot model to draw: `override` if given, else the first of `URDF_CANDIDATES`."""
    if override is not None:
        return override
    return next((p for p in URDF_CANDIDATES if p.is_file()), None)


def load_urdf(path: Path) -> UrdfTree:
    if not path.is_file():
        raise ViewError(f"{path}: no such robot model file")
    try:
        return UrdfTree.from_file_path(path, frame_prefix=FRAME_PREFIX)
    except Exception as e:  # noqa: BLE001 - the parser's errors are not typed
        raise ViewError(f"{path}: not a readable URDF ({' '.join(str(e).split())[:200]})") from None


@dataclass(frozen=True)
class TransformRows:
    """Joint transforms, one row per (sample, joint), ordered by sample then joint."""
    translation: np.ndarray          # N×3
    quaternion: np.ndarray           # N×4, xyzw
    parent_frame: list[str]
    child_frame: list[str]
    sample: list[int]                # the sample (row of the value matrix) of each row

    def columns(self) -> Any:
        """Transform3D columns, one instance per row."""
        return rr.Transform3D.columns(translation=self.translation, quaternion=self.quaternion,
                                      parent_frame=self.parent_frame, child_frame=self.child_frame)


def transform_rows(joints: Sequence[JointModel], values: np.ndarray) -> TransformRows:
    """The joints' transforms from a samples × joints value matrix (NaN: the sample does not
    name the joint, so it gets no row)."""
    samples, which = np.nonzero(~np.isnan(values))      # row-major: by sample, then joint
    trans, quats = np.zeros((len(samples), 3)), np.zeros((len(samples), 4))
    for k, j in enumerate(joints):
        rows = which == k
        if rows.any():
            trans[rows], quats[rows] = joint_transforms(j, values[samples[rows], k])
    parents = [FRAME_PREFIX + j.parent for j in joints]
    children = [FRAME_PREFIX + j.child for j in joints]
    return TransformRows(trans, quats, [parents[k] for k in which.tolist()], [children[k] for k in which.tolist()],
                         samples.tolist())


class RobotLayer(Layer):
    def __init__(self, urdf: Path | None) -> None:
        super().__init__()
        self.tree = load_urdf(urdf) if urdf is not None else None
        self.joints = [JointModel.of(j) for j in self.tree.joints()] if self.tree is not None else []
        self.movable = [j for j in self.joints if j.movable]
        self.index = {j.name: k for k, j in enumerate(self.movable)}
        self.samples: list[tuple[int, int | None, JointSample]] = []   # (t, step at the view, state)
        self.columns: dict[tuple[tuple[str, ...], int], tuple[np.ndarray, np.ndarray]] = {}
        self.chains: dict[tuple[str, ...], Chain | None] = {}
        self.seen: set[str] = set()
        self.pending: list[Chunk] = []

    # --- the model ----------------------------------------------------------
    def statics(self, ctx: ViewContext) -> Iterable[Chunk]:
        if self.tree is None:
            return
        root = f"/{self.tree.name}"
        model = []
        for chunk in self.tree.stream(include_joint_transforms=False).to_chunks():   # the SDK's URDF loader
            path = chunk.entity_path
            if "/collision_geometries" in path or not (path == root or path.startswith(root + "/")):
                continue          # the view draws the visual geometry only
            model.append(chunk.with_entity_path(E.ROBOT_MODEL + path[len(root):]))
        if model:
            yield Chunk(E.ROBOT_MODEL, chunks=tuple(model))
        fixed = [j for j in self.joints if not j.movable]
        if fixed:
            yield self._static_joints(ctx, E.ROBOT_STATIC_JOINTS, fixed)
        yield Timelines.static(E.ROBOT_MOUNT, rr.Transform3D(
            parent_frame=f"tf#{E.ROBOT}", child_frame=FRAME_PREFIX + self.tree.root_link().name))

    def _static_joints(self, ctx: ViewContext, path: str, joints: Sequence[JointModel]) -> Chunk:
        """The joints at 0 (their URDF origins), one static row each, as rerun's URDF loader
        writes them."""
        rows = transform_rows(joints, np.zeros((1, len(joints))))
        return Timelines.static_rows(path, rows.columns())

    # --- per step -----------------------------------------------------------
    def add(self, ctx: ViewContext, view: StepView) -> None:
        step = view.step
        for t, pose in view.base_samples:
            translation, quaternion = pose_fields(pose)
            self.serie(E.ROBOT, rr.Transform3D, with_step=False).add(
                view.index, t, 1, translation=[translation], quaternion=[quaternion])
            if t == view.view_ns:
                self.serie(E.ROBOT, rr.Transform3D).add(view.index, t, 1, translation=[translation],
                                                        quaternion=[quaternion])
        states = step.joint_states
        if states:
            self.seen.add("joints")
        if self.tree is None:
            return
        for k, js in enumerate(states):
            self.samples.append((js.stamp_ns, None, js))
            if k == 0:                      # the state the view was taken with
                self.samples.append((view.view_ns, view.index, js))
        self._arm_path(view)

    def _arm_path(self, view: StepView) -> None:
        step = view.step
        s = self.serie(E.ARM_PATH, rr.LineStrips3D, fields=("strips", "colors", "radii"))
        t = view.stamp_of(contract.ARM_TRAJECTORY)
        traj = step.arm_trajectory
        base = step.tf.lookup(contract.MAP_FRAME, contract.BASE_FRAME, t) if traj else None
        chain = None
        if traj is not None:
            key = tuple(traj[0])
            if key not in self.chains:
                self.chains[key] = Chain.to_end_effector(self.joints, traj[0])
            chain = self.chains[key]
        if traj is None or base is None or chain is None or not traj[1]:
            s.clear(view.index, t)
            return
        self.seen.add("arm")
        names, points = traj
        current = step.joint_state.as_dict() if step.joint_state is not None else {}
        values = [{**current, **dict(zip(names, (float(v) for v in positions), strict=False))}
                  for _tfs, positions in points]
        strip = (base @ chain.poses(values))[:, :3, 3].tolist()
        s.add(view.index, t, 1, strips=[strip], colors=[ARM_COLOUR], radii=[0.015])

    def drain(self, ctx: ViewContext) -> Iterable[Chunk]:
        yield from super().drain(ctx)
        for with_step in (False, True):
            sel = [s for s in self.samples if (s[1] is not None) == with_step]
            if not sel or not self.movable:
                continue
            values = np.full((len(sel), len(self.movable)), np.nan)
            for r, (_t, _step, js) in enumerate(sel):
                src, dst = self._columns_of(js)
                values[r, dst] = js.positions[src]
            rows = transform_rows(self.movable, values)
            if not rows.sample:
                continue
            steps = [int(sel[r][1] or 0) for r in rows.sample] if with_step else None
            yield ctx.timelines.temporal(E.ROBOT_JOINTS, steps, [sel[r][0] for r in rows.sample], rows.columns())
        self.samples = []
        yield from self.pending
        self.pending = []

    def _columns_of(self, js: JointSample) -> tuple[np.ndarray, np.ndarray]:
        """(positions to take, columns of `movable` they go to) for a state's names, as
        `JointSample.as_dict` pairs them (a name given twice: its last value). Worked out
        once per list of names: a log's joint states all name the same joints."""
        key = (js.names, len(js.positions))
        found = self.columns.get(key)
        if found is None:
            last = {name: j for j, name in enumerate(js.names[:len(js.positions)])}
            pairs = [(j, self.index[name]) for name, j in last.items() if name in self.index]
            found = self.columns[key] = (np.array([j for j, _ in pairs], dtype=np.intp),
                                         np.array([k for _, k in pairs], dtype=np.intp))
        return found

    def finish(self, ctx: ViewContext) -> None:
        if self.tree is None:
            ctx.miss("robot model", "no fetch.urdf found (" + ", ".join(str(p) for p in URDF_CANDIDATES) + ")")
        if "joints" not in self.seen:
            ctx.miss("joint states", contract.JOINT_STATES)
            if self.movable:          # pose the arm at its zero rather than leave its links unplaced
                self.pending.append(self._static_joints(ctx, E.ROBOT_JOINTS, self.movable))
        if "arm" not in self.seen and self.tree is not None:
            ctx.miss("planned arm trajectory", contract.ARM_TRAJECTORY)
