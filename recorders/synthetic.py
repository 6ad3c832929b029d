"""A seeded synthetic-episode generator, for tests, benchmarks and the quick demo.

It draws simple flat-shaded rooms instead of rendering a simulator, but every step goes
through the real agent contract — prompt builder, oracle-format answer, action parser,
back-projection — and the real `EpisodeWriter`, so its files are ordinary episode logs.
The same seed gives the same bytes.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from owmm_logs import contract
from owmm_logs.agent.backproject import Target, back_project
from owmm_logs.agent.parse import Action, format_answer, parse_action
from owmm_logs.agent.prompt import build_prompt, task_instruction
from owmm_logs.agent.records import action_record, request_record
from owmm_logs.agent.types import GroundTruth, Prompt, PromptImage
from owmm_logs.episode import EpisodeInfo
from owmm_logs.geometry import (
    Intrinsics,
    Transform,
    make_transform,
    planar_pose,
    rpy_to_quat,
)
from owmm_logs.images import depth_to_mm, encode_png
from owmm_logs.writer import EpisodeWriter

OBJECTS = ("red apple", "yellow toy duck", "blue mug", "green cube", "wooden bowl", "orange ball")
RECEPTACLES = ("white 2-seater sofa", "oak dining table", "black tv stand", "grey kitchen counter",
               "tall wooden bookcase", "small bedside table")
FETCH_JOINTS = ("torso_lift_joint", "head_pan_joint", "head_tilt_joint", "shoulder_pan_joint",
                "shoulder_lift_joint", "upperarm_roll_joint", "elbow_flex_joint", "forearm_roll_joint",
                "wrist_flex_joint", "wrist_roll_joint", "l_gripper_finger_joint", "r_gripper_finger_joint")
# T_base_camera of a Fetch-like head camera 1.1 m up, tilted 0.3 rad down, in the ROS
# optical convention (z forward, x right, y down).
_OPTICAL = make_transform((0, 0, 0), rpy_to_quat(-math.pi / 2, 0, -math.pi / 2))
T_BASE_CAMERA = make_transform((0.15, 0.0, 1.1), rpy_to_quat(0, 0.3, 0)) @ _OPTICAL
NS = 1_000_000_000


@dataclass(frozen=True)
class SyntheticSpec:
    episode_id: str = "synthetic-0000"
    seed: int = 0
    steps: int = 8
    width: int = 512
    height: int = 512
    hfov_deg: float = 90.0
    noise: bool = False          # incompressible pixels (benchmarks that need big files)
    depth_mm: bool = True        # 16UC1 mm (as a real Fetch) or 32FC1 m
    split: str = "test"


def _phases() -> Iterator[str]:
    while True:
        yield from ("search_src", "nav", "nav", "pick", "search_goal", "nav", "nav", "place")


def _draw_room(rng: np.random.Generator, w: int, h: int, noise: bool) -> np.ndarray:
    img = np.empty((h, w, 3), np.uint8)
    top = rng.integers(120, 220, 3)
    bottom = rng.integers(40, 140, 3)
    ramp = np.linspace(0.0, 1.0, h)[:, None, None]
    img[:] = (top * (1 - ramp) + bottom * ramp).astype(np.uint8)
    for _ in range(int(rng.integers(3, 7))):
        x, y = int(rng.integers(0, w * 9 // 10)), int(rng.integers(h // 3, h * 9 // 10))
        cv2.rectangle(img, (x, y), (x + int(rng.integers(w // 12, w // 2)), y + int(rng.integers(h // 24, h // 4))),
                      tuple(int(c) for c in rng.integers(0, 255, 3)), -1)
    if noise:
        img ^= rng.integers(0, 256, img.shape, dtype=np.uint8)
    return img


N_SCENE_FRAMES = 8


def write_synthetic_episode(path: str | Path, spec: SyntheticSpec = SyntheticSpec()) -> Path:
    """Write one synthetic episode log to `path` and return the path."""
    rng = np.random.default_rng(spec.seed)
    k = Intrinsics.from_fov(spec.width, spec.height, spec.hfov_deg)
    info, frames = _episode_info(spec, rng)
    path = Path(path)
    t_scene = NS
    with EpisodeWriter(path, info) as w:
        scene_images = _write_scene_frames(w, rng, spec, t_scene)
        w.add_static_transforms(t_scene, [Transform(contract.MAP_FRAME, contract.ODOM_FRAME, np.eye(4))])
        history = ""
        x, y, yaw = 0.0, 0.0, 0.0
        phases = _phases()
        for step in range(spec.steps):
            phase = next(phases)
            t0 = t_scene + (step + 1) * 2 * NS
            base = planar_pose(x, y, yaw)
            view = _draw_view(rng, spec, phase, frames)
            answer = _answer(spec, k, view, base @ T_BASE_CAMERA, info.task, scene_images, history, phase, step, t0)
            x, y, yaw = _log_step(w, rng, k, answer, base, phase, step, t0, (x, y))
            history = answer.action.summarization or ""
        w.set_result("success", reason="synthetic episode: every step follows the ground truth",
                     metrics={}, steps_planned=spec.steps)
    return path


@dataclass(frozen=True)
class _View:
    """A step's drawn head-camera view: RGB, depth (m) and the expert's ground truth (its
    target's box drawn into both)."""
    img: np.ndarray
    depth: np.ndarray
    gt: GroundTruth


@dataclass(frozen=True)
class _Answer:
    """The oracle's answer to a step's prompt, parsed and back-projected."""
    prompt: Prompt
    text: str
    action: Action
    target: Target | None
    gt: GroundTruth               # the view's ground truth with the target's point
    depth: np.ndarray             # as logged: mm (16UC1) or m
    rgb: bytes                    # the PNG of the view


def _episode_info(spec: SyntheticSpec, rng: np.random.Generator) -> tuple[EpisodeInfo, tuple[int, int]]:
    """The episode record (object, receptacles and task drawn from `rng`) and the scene frames
    (1-based) that show the source and the goal."""
    obj = OBJECTS[int(rng.integers(len(OBJECTS)))]
    src, goal = (RECEPTACLES[i] for i in rng.choice(len(RECEPTACLES), 2, replace=False))
    task = task_instruction(obj, src, goal)
    src_frame, goal_frame = (int(i) + 1 for i in rng.choice(N_SCENE_FRAMES, 2, replace=False))
    info = EpisodeInfo(episode_id=spec.episode_id, task=task, scene=f"synthetic_{spec.seed:04d}",
                       split=spec.split, seed=spec.seed, source="synthetic",
                       extra={"object": obj, "source_receptacle": src, "goal_receptacle": goal,
                              "camera": {"width": spec.width, "height": spec.height, "hfov_deg": spec.hfov_deg},
                              "source_frame": src_frame, "goal_frame": goal_frame})
    return info, (src_frame, goal_frame)


def _write_scene_frames(w: EpisodeWriter, rng: np.random.Generator, spec: SyntheticSpec,
                        t_scene: int) -> list[PromptImage]:
    """Draw and log the scene frames, each from a random camera pose; the prompt's images of them."""
    scene_images: list[PromptImage] = []
    for i in range(1, N_SCENE_FRAMES + 1):
        pose = planar_pose(float(rng.uniform(-4, 4)), float(rng.uniform(-4, 4)),
                           float(rng.uniform(-math.pi, math.pi))) @ T_BASE_CAMERA
        data = encode_png(_draw_room(rng, spec.width, spec.height, spec.noise))
        w.add_scene_frame(i, data, "png", pose, t_scene + i)
        scene_images.append(PromptImage(data, "png", "scene", i, contract.SCENE_IMAGES, t_scene + i))
    return scene_images


def _draw_view(rng: np.random.Generator, spec: SyntheticSpec, phase: str, frames: tuple[int, int]) -> _View:
    """A step's view in `phase`: a room, a floor-ish depth ramp and the phase's ground truth
    (a search names its frame; otherwise a target box, drawn into the image and the depth)."""
    img = _draw_room(rng, spec.width, spec.height, spec.noise)
    # Depth: a floor-ish ramp, nearer at the bottom; the target sits on it.
    rows = np.linspace(4.0, 1.2, spec.height, dtype=np.float32)[:, None]
    depth = np.repeat(rows, spec.width, axis=1)
    if phase.startswith("search"):
        gt = GroundTruth("search_scene_frame", frame=frames[0] if phase == "search_src" else frames[1])
    else:
        gt = _draw_target(rng, spec, phase, img, depth)
    if rng.random() < 0.05:   # real depth has holes
        depth[int(rng.integers(spec.height)), :] = 0.0
    return _View(img, depth, gt)


def _draw_target(rng: np.random.Generator, spec: SyntheticSpec, phase: str, img: np.ndarray,
                 depth: np.ndarray) -> GroundTruth:
    """Draw the target of a nav / pick / place step into `img` and `depth`; its ground truth."""
    unit = spec.width / 512     # box sizes as at 512² (20×20 px for waypoints)
    bw, bh = ((max(2, round(20 * unit)),) * 2 if phase == "nav" else
              (int(rng.integers(30, 90) * unit), int(rng.integers(30, 90) * unit)))
    bx = int(rng.integers(bw, spec.width - 2 * bw))
    by = int(rng.integers(spec.height // 2, spec.height - 2 * bh))
    colour = tuple(int(c) for c in rng.integers(0, 255, 3))
    cv2.rectangle(img, (bx, by), (bx + bw, by + bh), colour, -1)
    depth[by:by + bh, bx:bx + bw] = float(rng.uniform(1.0, 2.5))
    box = (round(bx / spec.width * 1000), round(by / spec.height * 1000),
           round((bx + bw) / spec.width * 1000), round((by + bh) / spec.height * 1000))
    kind = {"nav": "nav_to_point", "pick": "pick", "place": "place"}[phase]
    return GroundTruth(kind, box=box)


def _answer(spec: SyntheticSpec, k: Intrinsics, view: _View, cam: np.ndarray, task: str,
            scene_images: list[PromptImage], history: str, phase: str, step: int, t0: int) -> _Answer:
    """The prompt of a step, the oracle-format answer following the ground truth, and what
    the agent contract reads from it (action, back-projected target)."""
    depth_arr = depth_to_mm(view.depth) if spec.depth_mm else view.depth
    rgb = encode_png(view.img)
    ego = PromptImage(rgb, "png", "ego", N_SCENE_FRAMES + 1, contract.RGB, t0)
    prompt = build_prompt(task, scene_images, ego, history)
    gt = view.gt
    reasoning = f"Step {step}: the robot is in phase {phase}."
    summary = f"The robot did {gt.action} at step {step}."
    text = format_answer(gt.action, box=gt.box, frame=gt.frame, reasoning=reasoning, summarization=summary)
    action = parse_action(text, num_frames=N_SCENE_FRAMES)
    target = None
    depth_m = depth_arr.astype(np.float32) / 1000.0 if spec.depth_mm else depth_arr
    if action.box is not None:
        target = back_project(action.box, depth_m, k, cam)
    gt_point = target.point if target is not None and target.valid else None
    return _Answer(prompt, text, action, target, GroundTruth(gt.action, gt.box, gt.frame, gt_point), depth_arr, rgb)


def _log_step(w: EpisodeWriter, rng: np.random.Generator, k: Intrinsics, answer: _Answer, base: np.ndarray, phase: str, step: int, t0: int,
              xy: tuple[float, float]) -> tuple[float, float, float]:
    """Log step `step` and its motion: the base moves toward a random point, the joints
    stream at 10 Hz (an arm trajectory for a pick or place). The base pose it ends at."""
    x, y = xy
    action, target, gt = answer.action, answer.target, answer.gt
    with w.begin_step(t0) as s:
        s.camera(t0, answer.rgb, "png", answer.depth, k)
        s.tf(t0, [Transform(contract.ODOM_FRAME, contract.BASE_FRAME, base),
                  Transform(contract.BASE_FRAME, contract.CAMERA_FRAME, T_BASE_CAMERA)])
        positions = rng.uniform(-1, 1, len(FETCH_JOINTS))
        s.request(t0, request_record(answer.prompt, step, "oracle", {}))
        s.response(t0, answer.text)
        s.action(t0, action_record(action, step, target))
        if target is not None and target.valid and target.point is not None:
            s.target(t0, target.point)
        # Motion: the base moves toward the target, joints stream at 10 Hz.
        nx, ny = x + float(rng.uniform(-1, 1)), y + float(rng.uniform(-1, 1))
        nyaw = math.atan2(ny - y, nx - x)
        poses = [planar_pose(x + (nx - x) * a, y + (ny - y) * a, nyaw) for a in np.linspace(0, 1, 6)]
        s.path(t0, poses)
        # the writer takes sequences of floats: lists of the same float64 values, the same bytes
        if gt.action in ("pick", "place"):
            s.arm_trajectory(t0, FETCH_JOINTS[3:10],
                             [(0.5 * j, (positions[3:10] * (j / 4)).tolist()) for j in range(5)])
        for j in range(5):
            tj = t0 + (j + 1) * NS // 10
            s.joint_state(tj, FETCH_JOINTS, (positions + 0.01 * j).tolist(), [0.1] * len(FETCH_JOINTS))
            s.tf(tj, [Transform(contract.ODOM_FRAME, contract.BASE_FRAME, poses[j + 1])])
        s.end(t0 + NS, model="oracle", latency_s=None, outcome="ok",
              ground_truth=gt.to_json(), phase=phase)
    return nx, ny, nyaw
