"""The agent loop: each step asks a model, executes its action in the simulator, and logs.

Per step: render the head camera; the expert states the ground truth; build the prompt
(agent contract) and ask the model; parse the answer, back-project its box; execute the
action with our planners; log everything through `EpisodeWriter` — frames, depth, camera
info, tf and joint states during motion (10 Hz), request / response / action, path, arm
trajectory, target, and the step record carrying the ground truth. The result metadata
holds the episode's metrics facts at both tolerances and why it ended.

A model that answers garbage or impossible targets never crashes the loop: the step is
logged as invalid and the episode goes on, or ends with a stated reason.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from owmm_logs import contract
from owmm_logs.agent.backproject import Target, back_project
from owmm_logs.agent.green_points import draw_green_points
from owmm_logs.agent.parse import Action, parse_action
from owmm_logs.agent.prompt import Prompt, build_prompt
from owmm_logs.agent.records import action_record, request_record
from owmm_logs.agent.types import GroundTruth, PromptImage
from owmm_logs.contract import OUTCOME_OK as OK
from owmm_logs.contract import RGB_FORMATS
from owmm_logs.episode import EpisodeInfo
from owmm_logs.errors import ModelError
from owmm_logs.geometry import planar_pose
from owmm_logs.images import depth_to_mm, encode_rgb
from owmm_logs.metrics import EPISODIC_TOLERANCES, episode_passes
from owmm_logs.vlm.base import Model, ModelRequest, answering_in, model_box_format
from owmm_logs.vlm.oracle import ORACLE_ID
from owmm_logs.writer import EpisodeWriter, NullEpisodeWriter, StepWriter

from ..hops import MAX_HOP_M
from .expert import SEARCH_GOAL, SEARCH_SOURCE, Expert, View
from .planning import STRICT_GRASP_RADIUS
from .scenes import DEFAULT_VARIETY, Variety, scene_assets
from .sim import Sim
from .workspace import green_points

NS = 1_000_000_000
LOG_HZ = 10                        # joint states and tf during motion
STEP_GAP_NS = 1_000_000            # sim time between one step's end and the next start
DEAD_LOOP_REPEATS = 3              # the same search answer more than twice in a row
NO_PROGRESS_REPEATS = 3            # the same action this often in a row with the robot standing still
NO_PROGRESS_M = 0.05               # … moving less than this in all
BACK_AND_FORTH_STEPS = 6           # step ends alternating between two poses this long
SAME_POSE_M = 0.15
MATCH_UNITS = 2.0                  # an answer's box centre this near the ground truth's is the expert's
MODEL_ERRORS_IN_A_ROW = 3          # then the model is unavailable, not merely wrong
FLOOR_Z = 0.2                      # targets below this are floor waypoints


@dataclass
class EpisodeFacts:
    """What happened, as the episodic metrics need it (`owmm_logs.metrics.EPISODE_FACT_KEYS`)."""
    retrieved_object: bool = False
    retrieved_goal: bool = False
    base_to_object_at_pick: float | None = None
    base_to_goal_at_place: float | None = None
    ee_to_object_at_pick: float | None = None
    object_to_goal: float | None = None          # after a place; None if never placed
    dead_loop: bool = False
    invalid_steps: int = 0

    def facts(self, eid: str) -> dict[str, Any]:
        def r(v: float | None) -> float | None:
            return None if v is None else round(float(v), 4)
        return {"episode_id": eid, "object_to_goal_m": r(self.object_to_goal),
                "retrieved_object_frame": self.retrieved_object, "retrieved_goal_frame": self.retrieved_goal,
                "base_to_object_m": r(self.base_to_object_at_pick), "base_to_goal_m": r(self.base_to_goal_at_place),
                "grasp_to_object_m": r(self.ee_to_object_at_pick), "dead_loop": self.dead_loop}

    def metrics(self, eid: str) -> dict[str, Any]:
        """The result record's metrics: the facts, and which criteria they pass at each tolerance."""
        facts = self.facts(eid)
        return {**facts, "invalid_steps": self.invalid_steps,
                **{tol: episode_passes(facts, tol) for tol in EPISODIC_TOLERANCES}}


@dataclass
class EpisodeResult:
    episode_id: str
    path: Path | None
    outcome: str
    reason: str
    steps: int
    metrics: dict[str, Any] = field(default_factory=dict)


def episode_id(split: str, seed: int) -> str:
    return f"{split}-{seed:06d}"


@dataclass(frozen=True)
class _StepView:
    """What a step saw: the head camera's pose, depth (mm as logged, and m), the expert's
    ground truth, the arm's reachable points in view and the ego image given to the model."""
    cam: np.ndarray
    depth_mm: np.ndarray
    depth_m: np.ndarray
    gt: GroundTruth
    reach: np.ndarray
    png: bytes
    ego: PromptImage


class _Episode:
    """One episode's state; `run` drives it."""

    def __init__(self, sim: Sim, model: Model, writer: EpisodeWriter | NullEpisodeWriter,
                 eid: str, max_steps: int, grasp_radius: float, max_hop_m: float = MAX_HOP_M,
                 arm_workspace: bool = False, rgb_format: str = "png") -> None:
        self.sim, self.model, self.w, self.eid = sim, model, writer, eid
        self.max_steps, self.grasp_radius = max_steps, grasp_radius
        self.expert = Expert(sim)
        self.facts = EpisodeFacts()
        self.intrinsics = sim.intrinsics       # the head camera's
        self.scene_images: list[PromptImage] = []
        self.history = ""
        self.last_error = ""
        # The oracle policy drives as the expert does (its trajectory, its sample frames)
        # and carries the authors' phase sentences as its history; any other model's answers
        # are executed literally and its own summarization is its history.
        self.drives_as_expert = model.model_id == ORACLE_ID
        # the convention the model's boxes are read in (its box_format option; a log's own: xyxy)
        self.box_format = model_box_format(model) or "xyxy"
        self.loops = _LoopWatch()
        self.released = False          # a place let go of the object: the episode ends
        # the authors' arm_workspace_rgb variant: the model sees the arm's reachable points
        # drawn green on its view, and the prompt says what they mean
        self.arm_workspace = bool(arm_workspace)
        self.rgb_format = rgb_format

    # --- the preamble -------------------------------------------------------
    def write_preamble(self) -> None:
        pm = self.sim.premap()
        for f in pm.frames:
            data = encode_rgb(f.rgb, self.rgb_format)
            stamp = f.index           # pre-mapping happened before the episode's clock started
            self.w.add_scene_frame(f.index, data, self.rgb_format, f.camera_pose, stamp)
            self.scene_images.append(PromptImage(data, self.rgb_format, "scene", f.index, contract.SCENE_IMAGES,
                                                 stamp))
        self.w.add_static_transforms(0, list(self.sim.tf_static()))
        grid = self.sim.occupancy
        self.w.add_map(0, grid.resolution, _pose((grid.origin[0], grid.origin[1], 0.0)), grid.data)

    # --- logging helpers ------------------------------------------------------
    def _log_state(self, s: StepWriter, t_ns: int) -> None:
        js = self.sim.joint_state()
        # as lists: the writer takes sequences of floats (the values, and so the bytes, are the same)
        s.joint_state(t_ns, js.names, js.positions.tolist(), js.velocities.tolist())
        s.tf(t_ns, list(self.sim.tf()))

    # --- execution ------------------------------------------------------------
    def _drive(self, s: StepWriter, plan: Any) -> str:
        if not plan.ok:
            return f"no path: {plan.reason}"
        s.path(self.sim.time_ns, [np.asarray(_pose(p)) for p in plan.poses()])
        final = self._log_motion(s, self.sim.follow(plan))
        return OK if final is None or final.done else "stopped before the goal"

    def _replay_ticks(self, s: StepWriter, ticks: list[Any]) -> str:
        """Drive the expert's own trajectory: the tick states it planned, in order."""
        if ticks:
            s.path(self.sim.time_ns, [_pose((t.x, t.y, t.yaw)) for t in ticks])
            self._log_motion(s, self.sim.drive_states(ticks))
        return OK

    def _log_motion(self, s: StepWriter, states: Any) -> Any:
        """Drive through `states` (an iterator that moves the base), logging joint states
        and tf at `LOG_HZ` and at the end; the last state (None: none)."""
        period = NS // LOG_HZ
        last = self.sim.time_ns
        final = None
        for state in states:
            final = state
            if state.t_ns - last >= period:
                self._log_state(s, state.t_ns)
                last = state.t_ns
        if final is not None and final.t_ns != last:
            self._log_state(s, final.t_ns)
        return final

    def _search(self, s: StepWriter, frame_index: int) -> str:
        sim = self.sim
        frame = sim.premap().frame(frame_index)
        outcome = self._drive(s, sim.plan_base_to_pose(frame.base_pose))
        # Stand as the robot stood when the frame was taken, so that it sees the same.
        sim.robot.set_joint_positions({"head_pan_joint": frame.head[0], "head_tilt_joint": frame.head[1],
                                       "torso_lift_joint": 0.0})
        holding = sim.held_object == self.expert.object_id
        if frame_index == self.expert.source_frame and not holding:
            self.expert.searched(SEARCH_SOURCE)
            self.facts.retrieved_object = True
        if frame_index == self.expert.goal_frame and holding:
            self.expert.searched(SEARCH_GOAL)
            self.facts.retrieved_goal = True
        return outcome

    def _pick(self, s: StepWriter, p: np.ndarray) -> str:
        sim = self.sim
        obj = sim.object_position()
        self.facts.base_to_object_at_pick = _min(self.facts.base_to_object_at_pick, sim.base_distance_to(obj))
        res = sim.pick(p, radius=self.grasp_radius)
        self._log_arm(s, res)
        if res.ee_position is not None:
            ee_d = float(np.linalg.norm(np.asarray(res.ee_position) - obj))
            self.facts.ee_to_object_at_pick = _min(self.facts.ee_to_object_at_pick, ee_d)
        if res.ok and res.object_id == self.expert.object_id:
            return OK
        if res.ok:
            return f"picked the wrong object ({res.object_name})"
        return f"pick failed: {res.reason}"

    def _place(self, s: StepWriter, p: np.ndarray) -> str:
        sim = self.sim
        self.facts.base_to_goal_at_place = _min(self.facts.base_to_goal_at_place,
                                                sim.base_distance_to(sim.goal_position()))
        res = sim.place(p)
        self._log_arm(s, res)
        self.released = bool(res.ok)
        return OK if res.ok else f"place failed: {res.reason}"

    def execute_as_expert(self, s: StepWriter) -> str:
        """Carry the step out as the expert would (`Expert.drive`)."""
        holding = self.sim.held_object == self.expert.object_id
        what, arg = self.expert.drive()
        if what == "turn":                # a search: the frame was the right one; turn in place
            if holding:
                self.facts.retrieved_goal = True
            else:
                self.facts.retrieved_object = True
            self.sim.drive_head()
            return self._replay_ticks(s, arg)            # type: ignore[arg-type]  # a turn's arg is its tick states
        if what == "approach":
            self.sim.drive_head()
            return self._replay_ticks(s, arg)            # type: ignore[arg-type]  # an approach's arg is its tick states
        if what == "pick":
            return self._pick(s, np.asarray(arg, float))
        if what == "place":
            return self._place(s, np.asarray(arg, float))
        return "invalid_action"

    def execute(self, s: StepWriter, action: Action, target: Target | None) -> str:
        """Carry a model's answer out literally with the planners."""
        sim = self.sim
        if not action.valid:
            return "invalid_action"
        if action.kind == "search_scene_frame":
            assert action.frame is not None
            return self._search(s, int(action.frame))
        if target is None or not target.valid or target.point is None:
            return "invalid_target: " + (target.reason if target is not None and target.reason else "no target")
        p = np.asarray(target.point, dtype=float)
        if action.kind == "nav_to_point":
            # A floor point is driven to and arrived at along the way; a point on furniture
            # is approached to within reach, facing it. The head keeps its navigation pose:
            # what the robot sees next is what lies where it stopped.
            sim.drive_head()
            plan = sim.plan_base_to_floor(p) if p[2] < FLOOR_Z else sim.plan_base_to(p)
            return self._drive(s, plan)
        if action.kind == "pick":
            return self._pick(s, p)
        if action.kind == "place":
            return self._place(s, p)
        return "invalid_action"  # pragma: no cover - parse_action only yields the four kinds

    def _log_arm(self, s: StepWriter, res: Any) -> None:
        traj = res.trajectory
        if traj is not None and len(traj):
            t0 = int(traj.times_ns[0])
            s.arm_trajectory(res.start_ns, traj.joint_names,
                             [((int(t) - t0) / NS, q) for t, q in zip(traj.times_ns, traj.positions)])
        period = NS // LOG_HZ
        last = None
        for t, js in res.states:
            if last is None or t - last >= period:
                s.joint_state(t, js.names, js.positions, js.velocities)
                last = t
        if res.states and last != res.states[-1][0]:
            t, js = res.states[-1]
            s.joint_state(t, js.names, js.positions, js.velocities)
        if res.states:
            s.tf(self.sim.time_ns, list(self.sim.tf()))

    # --- the loop ----------------------------------------------------------------
    def step(self, k: int) -> tuple[Action, GroundTruth, str]:
        """Step `k`: observe, ask the model, execute its answer and log the step."""
        t0 = self.sim.time_ns
        view = self._observe(t0)
        prompt = build_prompt(self.sim.instruction, self.scene_images, view.ego, self.history,
                              arm_workspace=self.arm_workspace)
        request = request_record(prompt, k, self.model.model_id, self.model.decoding)
        text, latency, error = self._ask(prompt, request, k, view.gt)
        action = parse_action(text, num_frames=len(self.scene_images), box_format=self.box_format)
        target = None
        if action.valid and action.box is not None:
            target = back_project(action.box, view.depth_m, self.intrinsics, view.cam)
        outcome = self._log_step(k, t0, view, request, text, latency, error, action, target)
        self._advance_history(action, view.gt)
        return action, view.gt, outcome

    def _observe(self, t0: int) -> _StepView:
        """Render the head camera, let the expert state the ground truth, and make the
        prompt's ego image (with the arm's reachable points drawn in the arm-workspace variant)."""
        sim = self.sim
        img = sim.render_image()
        cam = sim.camera_pose()
        depth_mm = depth_to_mm(img.depth)
        depth_m = depth_mm.astype(np.float32) * np.float32(0.001)   # what the log holds
        gt = self.expert.decide(View(depth_m, img.seg, cam))
        # the arm's reachable points in view, logged every step (an export can draw the
        # arm-workspace variant from any log); with `arm_workspace` the model sees them
        reach = green_points(depth_m, self.intrinsics, cam, sim.base_pose(), exclude=img.seg == sim.robot.body_id)
        png = encode_rgb(draw_green_points(img.rgb, reach) if self.arm_workspace else img.rgb, self.rgb_format)
        ego = PromptImage(png, self.rgb_format, "ego", len(self.scene_images) + 1, contract.RGB, t0)
        return _StepView(cam, depth_mm, depth_m, gt, reach, png, ego)

    def _ask(self, prompt: Prompt, request: dict[str, Any], k: int,
             gt: GroundTruth) -> tuple[str, float | None, str | None]:
        """The model's answer to `prompt` (text, latency s, error): a model error is an empty
        answer. How the prompt was laid out for the server and how its answer ended go into
        `request`."""
        try:
            with answering_in(self.box_format):
                answer = self.model.answer(ModelRequest(prompt, f"{self.eid}:{k}", gt, self.box_format))
        except ModelError as e:
            self.last_error = str(e)[:200]
            return "", None, str(e)
        # how the prompt was laid out for the server, and how its answer ended ("length": cut)
        request.update({k2: answer.extra[k2] for k2 in ("layout", "finish_reason")
                        if answer.extra.get(k2) is not None})
        return answer.text, answer.latency_s, None

    def _log_step(self, k: int, t0: int, view: _StepView, request: dict[str, Any], text: str,
                  latency: float | None, error: str | None, action: Action, target: Target | None) -> str:
        """Log step `k` and carry its action out inside it; the step's outcome."""
        sim = self.sim
        with self.w.begin_step(t0) as s:
            s.camera(t0, view.png, self.rgb_format, view.depth_mm, self.intrinsics)
            self._log_state(s, t0)
            s.request(t0, request)
            s.response(t0, text)
            s.action(t0, action_record(action, k, target))
            if target is not None and target.valid and target.point is not None:
                s.target(t0, target.point)
            outcome = self._carry_out(s, error, action, view.gt, target)
            if not action.valid:
                self.facts.invalid_steps += 1
            extra: dict[str, Any] = {"phase": view.gt.extra.get("phase"),
                                     "action": action.kind if action.valid else None,
                                     "green_points": view.reach.tolist()}
            if error:
                extra["error"] = error[:300]
            s.end(max(sim.time_ns, t0), model=self.model.model_id, latency_s=latency, outcome=outcome,
                  ground_truth=view.gt.to_json(), **extra)
        sim.time_ns = max(sim.time_ns, s.end_ns) + STEP_GAP_NS
        return outcome

    def _carry_out(self, s: StepWriter, error: str | None, action: Action, gt: GroundTruth,
                   target: Target | None) -> str:
        """Execute the answer: as the expert would when it is the expert's own (the oracle),
        else literally; nothing when the model failed to answer."""
        if error:
            return "model_error"
        if self.drives_as_expert and _matches(action, gt):
            return self.execute_as_expert(s)
        return self.execute(s, action, target)

    def _advance_history(self, action: Action, gt: GroundTruth) -> None:
        """The next prompt's history: the expert's phase sentence when the oracle drove as the
        expert, else the model's own summarization (if it gave one)."""
        if self.drives_as_expert and _matches(action, gt):
            self.history = str(gt.extra.get("history_next") or self.history)
        elif action.valid and action.summarization:
            self.history = action.summarization

    def run(self) -> tuple[str, str, int]:
        self.sim.time_ns = max(self.sim.time_ns, NS)     # the episode clock starts at 1 s
        errors = 0
        for k in range(self.max_steps):
            action, _gt, outcome = self.step(k)
            errors = errors + 1 if outcome == "model_error" else 0
            if errors >= MODEL_ERRORS_IN_A_ROW:
                return "model_unavailable", (f"the model failed to answer {errors} steps in a row "
                                             f"(last: {self.last_error})"), k + 1
            if self.released:
                self.facts.object_to_goal = self.sim.object_to_goal_distance()
                if self.facts.object_to_goal <= EPISODIC_TOLERANCES["strict"]["task_success"]:
                    return "success", f"placed the object {self.facts.object_to_goal:.2f} m from the goal", k + 1
                return "placed_off_goal", (f"released the object {self.facts.object_to_goal:.2f} m from the "
                                           "goal receptacle"), k + 1
            looped = self.loops.see(action, self.sim.base_pose()[:2], self.sim.held_object >= 0)
            if looped:
                self.facts.dead_loop = True
                return "dead_loop", looped, k + 1
        return "step_limit", f"no success within {self.max_steps} steps", self.max_steps


def _matches(action: Action, gt: GroundTruth) -> bool:
    """Whether an answer is the expert's own: its action, and its frame or (within
    `MATCH_UNITS`) its box centre."""
    if not action.valid or action.kind != gt.action:
        return False
    if action.kind == "search_scene_frame":
        return action.frame == gt.frame
    if action.box is None or gt.box is None:
        return False
    a, g = action.box, gt.box
    return math.hypot((a[0] + a[2] - g[0] - g[2]) / 2, (a[1] + a[3] - g[1] - g[3]) / 2) <= MATCH_UNITS


class _LoopWatch:
    """The dead-loop detector, fed each executed step: the same search answer more than
    twice in a row; a search of a frame already searched in this phase after navigating
    (a repeated search → navigation cycle); the same action `NO_PROGRESS_REPEATS` times in a
    row while the robot stands still; step ends going back and forth between two poses."""

    def __init__(self) -> None:
        self.kinds: list[str | None] = []
        self.frames: list[int] = []
        self.ends: list[tuple[float, float]] = []
        self.searched: dict[bool, set[int]] = {False: set(), True: set()}
        self.holding: list[bool] = []

    def see(self, action: Action, end_xy: tuple[float, float], holding: bool) -> str | None:
        kind: str | None = action.kind if action.valid else "invalid"
        held_before = self.holding[-1] if self.holding else holding
        self.kinds.append(kind)
        self.ends.append((float(end_xy[0]), float(end_xy[1])))
        self.holding.append(holding)
        if kind == "search_scene_frame":
            f = int(action.frame or 0)
            self.frames.append(f)
            if len(self.frames) >= DEAD_LOOP_REPEATS and len(set(self.frames[-DEAD_LOOP_REPEATS:])) == 1:
                return f"answered search_scene_frame {f} {DEAD_LOOP_REPEATS} times in a row"
            navigated = len(self.kinds) >= 2 and self.kinds[-2] != "search_scene_frame"
            if navigated and f in self.searched[held_before]:
                return f"searched Image-{f} again after navigating (a repeated search → navigation cycle)"
            self.searched[held_before].add(f)
        else:
            self.frames.clear()
        n = NO_PROGRESS_REPEATS
        if (len(self.kinds) >= n and len(set(self.kinds[-n:])) == 1 and len(set(self.holding[-n - 1:])) == 1
                and len(self.ends) > n):
            moved = sum(math.dist(a, b) for a, b in zip(self.ends[-n - 1:-1], self.ends[-n:]))
            if moved < NO_PROGRESS_M:
                return f"answered {kind} {n} times in a row without the robot getting anywhere"
        m = BACK_AND_FORTH_STEPS
        if len(self.ends) >= m:
            e = self.ends[-m:]
            if (all(math.dist(e[i], e[i + 2]) <= SAME_POSE_M for i in range(m - 2))
                    and math.dist(e[-1], e[-2]) > 2 * SAME_POSE_M):
                return f"went back and forth between two poses for {m} steps"
        return None


def _min(a: float | None, b: float) -> float:
    return b if a is None else min(a, b)


def _pose(p: Any) -> np.ndarray:
    x, y, yaw = (float(v) for v in p[:3])
    return planar_pose(x, y, yaw)


def episode_info(sim: Sim, eid: str, model_id: str, grasp_radius: float, max_hop_m: float = MAX_HOP_M,
                 model_options: Mapping[str, Any] | None = None, box_format: str = "xyxy",
                 arm_workspace: bool = False, rgb_format: str = "png") -> EpisodeInfo:
    ep = sim.scene.episode
    pm = sim.premap()
    k = sim.intrinsics
    return EpisodeInfo(
        episode_id=eid, task=sim.instruction, scene=sim.scene.scene_id, split=sim.split, seed=sim.seed,
        robot="fetch", source="sim",
        extra={"object": ep.object_name, "source_receptacle": ep.source_name, "goal_receptacle": ep.goal_name,
               "source_frame": pm.source_index, "goal_frame": pm.goal_index,
               "object_position": [round(float(v), 6) for v in sim.object_position()],
               "source_position": [round(float(v), 6) for v in sim.source_position()],
               "goal_position": [round(float(v), 6) for v in sim.goal_position()],
               "scene_frame_base_poses": {str(f.index): [round(float(v), 6) for v in f.base_pose] for f in pm.frames},
               "camera": {"width": k.width, "height": k.height, "hfov_deg": round(k.hfov_deg, 6)},
               "policy": model_id, "grasp_radius_m": grasp_radius, "renderer": sim.renderer,
               "head_tilt_rad": sim.head_tilt, "max_hop_m": max_hop_m,
               # what the scene is made of: the held-out split is checked on these
               "scene_assets": scene_assets(sim.scene),
               "box_format": box_format,
               # the head-camera images hold the green points the model saw (an arm-workspace log)
               **({"arm_workspace": True} if arm_workspace else {}),
               # camera frames stored lossy (a log of PNG frames, as before, says nothing)
               **({"rgb_format": rgb_format} if rgb_format != "png" else {}),
               # the oracle drives as the expert: its histories are the phase sentences
               **({"history": contract.EXPERT_HISTORY} if model_id == ORACLE_ID else {}),
               # provenance of a non-default scene variety and of backend options the model
               # was loaded with (default logs stay as they were)
               **({} if sim.variety.is_default else {"variety": sim.variety.to_json()}),
               **({"model_options": dict(model_options)} if model_options else {})})


def record_episode(split: str, seed: int, model: Model, output: str | Path | None, *,
                   max_steps: int = 30, width: int = 512, height: int = 512, hfov: float = 90.0,
                   grasp_radius: float = STRICT_GRASP_RADIUS, renderer: str = "auto",
                   max_hop_m: float = MAX_HOP_M, variety: Variety = DEFAULT_VARIETY,
                   model_options: Mapping[str, Any] | None = None, arm_workspace: bool = False,
                   rgb_format: str = "png") -> EpisodeResult:
    """Run one episode of scene `seed` of `split` with `model` and log it to `output`
    (None: run with a null sink, nothing written). The renderer that drew its frames is in
    the episode record (`renderer`): the pixels depend on it. `model_options`, the backend
    options `model` was loaded with in their recorded form (`recorded_model_options`), go
    into the record as `model_options` when there are any."""
    if rgb_format not in RGB_FORMATS:
        raise ValueError(f"rgb_format must be one of {', '.join(RGB_FORMATS)}, not {rgb_format!r}")
    eid = episode_id(split, seed)
    with Sim(split, seed, width, height, hfov, renderer=renderer, variety=variety) as sim:
        info = episode_info(sim, eid, model.model_id, grasp_radius, max_hop_m, model_options,
                            model_box_format(model) or "xyxy", arm_workspace, rgb_format)
        writer: EpisodeWriter | NullEpisodeWriter = (EpisodeWriter(output, info) if output is not None
                                                     else NullEpisodeWriter())
        with writer as w:
            ep = _Episode(sim, model, w, eid, max_steps, grasp_radius, max_hop_m, arm_workspace, rgb_format)
            ep.write_preamble()
            outcome, reason, steps = ep.run()
            metrics = ep.facts.metrics(eid)
            w.set_result(outcome, reason=reason, metrics=metrics)
    return EpisodeResult(eid, Path(output) if output is not None else None, outcome, reason, steps, metrics)
