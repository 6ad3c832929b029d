"""`Sim`: one episode's simulator — scene, robot, head camera, planners and the clock.

    sim = Sim("train", 7)                      # scene train-000007 and its episode
    rgb, depth, seg = sim.render()
    plan = sim.plan_base_to(sim.object_position())
    for state in sim.follow(plan):             # one state per tick (20 Hz by default)
        ...                                    # e.g. log sim.joint_state() at state.t_ns
    result = sim.pick(sim.object_position(), radius=0.15)
    ...
    sim.close()

Time is simulation time in integer nanoseconds (`time_ns`), advanced only by motion (one
tick per follower / arm-trajectory step) or :meth:`Sim.advance`; nothing reads a wall clock,
so the same split and seed give the same states, stamps and images on one machine.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import replace

import numpy as np
import pybullet as p

from owmm_logs.geometry import Intrinsics

from .occupancy import OccupancyGrid
from .planning import (
    DEFAULT_TICK_HZ,
    STRICT_GRASP_RADIUS,
    BasePlan,
    BasePlanner,
    BaseState,
    ManipulationResult,
    Manipulator,
    follow_path,
    tick_ns,
)
from .premap import Premap, capture_premap
from .quiet import quiet_fds
from .robot import (
    NAV_TILT_RANGE,
    ROBOT_RADIUS,
    FetchRobot,
    JointState,
    TfEdge,
    driving_head,
)
from .scenes import DEFAULT_VARIETY, SPLIT_SALT, Scene, Variety, make_scene
from .sensors import DEFAULT_FAR, DEFAULT_NEAR, CameraImage, HeadCamera
from .vectors import Point

HEAD_SALT = 0x4EAD


class Sim:
    """The PyBullet Fetch simulator for scene `seed` of `split` (DIRECT client, no GUI)."""

    def __init__(self, split: str, seed: int, width: int = 512, height: int = 512, hfov: float = 90.0,
                 *, tick_hz: float = DEFAULT_TICK_HZ, renderer: str = "auto", near: float = DEFAULT_NEAR,
                 far: float = DEFAULT_FAR, grid_resolution: float = 0.05,
                 variety: Variety = DEFAULT_VARIETY) -> None:
        self.client = p.connect(p.DIRECT)
        try:
            p.setGravity(0, 0, -9.81, physicsClientId=self.client)
            p.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=self.client)
            # the camera first: an EGL renderer only draws bodies loaded after it
            self.camera = HeadCamera(self.client, width, height, hfov, near, far, renderer)
            self.scene: Scene = make_scene(split, seed, self.client, variety)
            light = self.scene.layout.lighting
            self.camera.set_light(light.direction, light.colour, light.ambient, light.diffuse, light.specular)
            self.variety = variety
            self.robot = FetchRobot(self.client, self.scene.robot_start)
        except Exception:
            p.disconnect(self.client)
            self.client = -1
            raise
        self.split, self.seed = split, int(seed)
        self.tick_hz = float(tick_hz)
        self.time_ns: int = 0
        self._grid_resolution = float(grid_resolution)
        self._grid: OccupancyGrid | None = None
        self._planner: BasePlanner | None = None
        self.manipulator = Manipulator(self.robot, self.scene, self.tick_hz)
        self._premap: Premap | None = None
        # The episode's driving tilt, from its own stream (the scene's is not disturbed).
        tilt_rng = np.random.default_rng(np.random.SeedSequence([HEAD_SALT, SPLIT_SALT[split], int(seed)]))
        self.head_tilt = round(float(tilt_rng.uniform(*NAV_TILT_RANGE)), 4)
        self.drive_head()

    # ---- facts ---------------------------------------------------------------------------
    @property
    def intrinsics(self) -> Intrinsics:
        return self.camera.intrinsics

    @property
    def renderer(self) -> str:
        return self.camera.renderer

    @property
    def instruction(self) -> str:
        return self.scene.instruction

    @property
    def tick_ns(self) -> int:
        return tick_ns(self.tick_hz)

    @property
    def occupancy(self) -> OccupancyGrid:
        """The scene's occupancy grid (computed once, from the initial geometry)."""
        if self._grid is None:
            self._grid = self.scene.occupancy(self._grid_resolution)
        return self._grid

    @property
    def planner(self) -> BasePlanner:
        if self._planner is None:
            self._planner = BasePlanner(self.occupancy, ROBOT_RADIUS)
        return self._planner

    @property
    def held_object(self) -> int:
        """Body id of the object in the gripper, -1 when none."""
        return self.manipulator.held

    def object_position(self) -> np.ndarray:
        """Current centre (AABB) of the episode's target object."""
        return self.scene.position(self.scene.episode.target_object_id)

    def goal_position(self) -> np.ndarray:
        """Centre of the goal receptacle's top surface."""
        return self.scene.surfaces[self.scene.episode.goal_receptacle_id].center

    def source_position(self) -> np.ndarray:
        """Centre of the source receptacle's top surface."""
        return self.scene.surfaces[self.scene.episode.source_receptacle_id].center

    def base_pose(self) -> tuple[float, float, float]:
        return self.robot.base_pose.as_tuple()

    def joint_state(self) -> JointState:
        return self.robot.joint_state()

    def tf(self) -> list[TfEdge]:
        """The dynamic tf edges now (map→odom→base_link and every movable joint)."""
        return self.robot.tf_dynamic()

    def tf_static(self) -> list[TfEdge]:
        return self.robot.tf_static()

    # ---- sensing -------------------------------------------------------------------------
    def camera_pose(self) -> np.ndarray:
        """Map pose (4×4) of head_camera_rgb_optical_frame (x right, y down, z forward)."""
        return self.robot.camera_pose()

    def render(self, segmentation: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rgb uint8 H×W×3, depth float32 metres H×W, segmentation int32 body ids H×W)."""
        img = self.camera.render(self.camera_pose(), segmentation)
        return img.rgb, img.depth, img.seg

    def render_image(self, segmentation: bool = True) -> CameraImage:
        return self.camera.render(self.camera_pose(), segmentation)

    def look_at(self, point: Point) -> tuple[float, float]:
        """Point the head camera at a map point; returns (pan, tilt)."""
        return self.robot.look_at(point)

    def drive_head(self) -> None:
        """Put the head in the episode's driving pose (straight ahead, `head_tilt` down)."""
        self.robot.set_joint_positions({**driving_head(self.head_tilt), "torso_lift_joint": 0.0})

    def premap(self) -> Premap:
        """The episode's 8 scene frames (computed once; the robot is put back afterwards)."""
        if self._premap is None:
            self._premap = capture_premap(self.scene, self.robot, self.camera, self.occupancy,
                                          head_tilt=self.head_tilt)
        return self._premap

    # ---- motion --------------------------------------------------------------------------
    def advance(self, dt_ns: int) -> int:
        """Let simulation time pass (e.g. while a model thinks); returns the new time."""
        if dt_ns < 0:
            raise ValueError("time cannot go back")
        self.time_ns += int(dt_ns)
        return self.time_ns

    def plan_base_to(self, point: Point, d_min: float = 0.45, d_pref: float = 0.7,
                     d_max: float = 0.95) -> BasePlan:
        """A collision-free base path to a free pose within reach of map `point`, facing it."""
        return self.planner.plan_to_point(self.base_pose(), point, d_min, d_pref, d_max)

    def plan_base_to_floor(self, point: Point) -> BasePlan:
        """A base path to a floor point, arriving along its last leg (`BasePlanner.plan_to_floor_point`)."""
        return self.planner.plan_to_floor_point(self.base_pose(), point)

    def plan_base_to_pose(self, pose: Sequence[float]) -> BasePlan:
        """A base path to pose (x, y, yaw) — e.g. a scene frame's recorded base pose."""
        return self.planner.plan_to_pose(self.base_pose(), pose)

    def follow(self, plan: BasePlan) -> Iterator[BaseState]:
        """Drive `plan`; yields the base state every tick and advances `time_ns` with it.
        A failed plan yields nothing."""
        for state in follow_path(self.robot, plan, self.time_ns, self.tick_hz):
            self.time_ns = state.t_ns
            yield state

    def drive_states(self, states: Sequence[BaseState]) -> Iterator[BaseState]:
        """Drive the base through tick states planned beforehand (a dry run of `follow` on a
        `GhostBase`): each tick applies its (v, ω) and stands at its pose; stamps are now's."""
        dt_ns = self.tick_ns
        for st in states:
            self.robot.apply_base_velocity(st.v, st.w, dt_ns / 1e9)
            self.robot.set_base_pose(st.x, st.y, st.yaw)
            self.time_ns += dt_ns
            yield replace(st, t_ns=self.time_ns)
        self.robot.stop_base()

    def navigate(self, plan: BasePlan) -> list[BaseState]:
        """Drive `plan` to its end; the states it passed."""
        return list(self.follow(plan))

    def pick(self, target_point: Point, radius: float = STRICT_GRASP_RADIUS) -> ManipulationResult:
        """Reach `target_point`, grasp (suction) the nearest object within `radius` of the
        gripper, lift and carry. Time advances by the arm motion."""
        return self._timed(self.manipulator.pick(target_point, self.time_ns, radius))

    def pick_stage(self, target_point: Point, radius: float = STRICT_GRASP_RADIUS) -> ManipulationResult:
        """One agent step's share of a staged pick (`Manipulator.pick_stage`): the arm reaches
        towards `target_point`; the last stage grasps. Time advances by the arm motion."""
        return self._timed(self.manipulator.pick_stage(target_point, self.time_ns, radius))

    def place_stage(self, target_point: Point) -> ManipulationResult:
        """One agent step's share of a staged place; the last stage releases."""
        return self._timed(self.manipulator.place_stage(target_point, self.time_ns))

    def _timed(self, res: ManipulationResult) -> ManipulationResult:
        self.time_ns = max(self.time_ns, res.end_ns)
        return res

    def place(self, target_point: Point, settle_steps: int = 0) -> ManipulationResult:
        """Carry the held object above `target_point`, release it onto the surface below."""
        return self._timed(self.manipulator.place(target_point, self.time_ns, settle_steps=settle_steps))

    # ---- episode facts -------------------------------------------------------------------
    def object_to_goal_distance(self) -> float:
        """Distance from the target object's centre to the goal receptacle's top surface."""
        surf = self.scene.surfaces[self.scene.episode.goal_receptacle_id]
        return surf.distance(self.object_position())

    def base_distance_to(self, point: Point) -> float:
        b = self.robot.base_pose
        return math.hypot(float(point[0]) - b.x, float(point[1]) - b.y)

    # ---- lifetime ------------------------------------------------------------------------
    def close(self) -> None:
        if self.client is not None and self.client >= 0:
            try:
                if getattr(self, "camera", None) is not None and self.camera.renderer == "egl":
                    with quiet_fds():
                        p.disconnect(self.client)
                else:
                    p.disconnect(self.client)
            except p.error:   # already gone
                pass
            self.client = -1

    def __enter__(self) -> Sim:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:   # best effort
        try:
            self.close()
        except Exception:   # noqa: BLE001 - a finaliser must not raise, whatever closing hit
            pass
