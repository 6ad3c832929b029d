"""The privileged expert: what the authors' oracle does at each step, from the simulator's state.

It follows the paper's phases — search the source frame → navigate → pick → search the goal
frame → navigate → place — and states each step's ground truth (`GroundTruth`) the way the
authors' data pipeline labels its samples (their `dataset_make_script.py`, `annotation.py`
and `process_qa.py`, public in HHYHRHY/OWMM-Agent):

* **Two searches per episode**: the first step, and the step after the pick.
* **An approach is one driven trajectory.** After a search the expert plans one base path to
  a stand pose in reach of the target, facing it (`Approach`), and dry-runs the follower on
  it (`planning.GhostBase`): the robot will drive exactly those poses. The trajectory is
  measured in *Habitat frames*: the authors' oracle (habitat-lab `OracleNavAction`,
  `lin_speed` = `ang_speed` = 10 with unit forward / turn velocity, integrated over
  1/`ctrl_freq` = 1/120 s) moves the base 1/12 m forward or turns it 1/12 rad per frame, so a
  tick of ours counts `max(|Δs| / (1/12 m), |Δψ| / (1/12 rad))` frames
  (`HABITAT_FRAME_M`, `HABITAT_FRAME_RAD`).
* **Navigation samples** start at the approach's first frame; each is labelled with the base
  position a fixed stretch further along the trajectory (`NAV_STRETCH_FRAMES` ±
  `NAV_STRETCH_JITTER` frames, drawn per sample; the approach's end once that lies within
  `END_SNAP_FRAMES` more), projected into the current view, stepped back frame by frame until
  it lies inside the image, clamped to it, as a 20 × 20 px box (at 512²).
* **Pick / place samples** are the last two approach frames and the arrival frame
  (`ARRIVAL_FRAMES`), the base turned to face the target: pick is labelled with the object's
  box, place with the goal receptacle's box (their visible parts, clipped to the image). No
  arm moves in any sample frame; the arm moves after the arrival frame's decision.
* **History**: the authors' fixed phase sentences (`History`), unchanged through the pick
  and place frames; none names the next action.

The oracle policy drives as the expert (`Expert.drive`): a navigation answer takes the robot
along the trajectory to the next sample frame, the first two pick / place answers one frame
further, the arrival frame's answer picks or places. Any other model's answers are executed
literally by the planners; the expert then plans a new approach from wherever the robot is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from owmm_logs.agent.backproject import box_from_pixels, project
from owmm_logs.agent.types import GroundTruth
from owmm_logs.geometry import invert, planar_pose

from .planning import BaseState, GhostBase, follow_path, reach_check
from .scenes import SPLIT_SALT
from .sim import Sim
from .vectors import Point, as_xyz

SEARCH_SOURCE, NAV_SOURCE, PICK = "search_source", "nav_source", "pick"
SEARCH_GOAL, NAV_GOAL, PLACE = "search_goal", "nav_goal", "place"

HABITAT_FRAME_M = 10.0 / 120.0     # one Habitat frame of the authors' oracle driving forward
HABITAT_FRAME_RAD = 10.0 / 120.0   # … or turning in place
NAV_STRETCH_FRAMES = 40            # how far ahead a navigation label lies (their sampling function's 40 ± 3)
NAV_STRETCH_JITTER = 3
END_SNAP_FRAMES = 14               # a stretch ending this near the approach's end goes to the end
ARRIVAL_FRAMES = 3                 # pick / place samples: frames k-2, k-1 and the arrival k
WAYPOINT_PX_AT_512 = 20            # the authors' navigation labels: a 20 × 20 px box at 512²
MIN_VISIBLE_PX = 30                # mask pixels for "visible in the current view", at 512²
# Stand bands (d_min, d_pref, d_max) tried in turn: base-to-target distances of the arrival.
STAND_BANDS = ((0.45, 0.7, 0.95), (0.45, 0.6, 0.8), (0.5, 0.85, 1.0), (0.45, 0.75, 1.2))
EXPERT_SALT = 0x0EC1E
MANIP_REACH_M = 1.0                # a model that drove this near, in reach and seeing it, has arrived
SETS_OFF_M = 0.01                  # the base has left its spot: the turn in place is over
IN_SIGHT_PX_AT_512 = 12000         # the authors' turn ends once the receptacle's box is this large
SIGHT_STRIDE = 4                   # frames between look-ahead renders while finding that frame
POSE_TOL = 1e-6                    # the robot stands where the approach says (same floats)


class History:
    """The authors' phase sentences (`process_qa.py`): what the robot's history says before
    each step. `after(kind, picked)` is the history after a step of that kind."""

    def __init__(self, obj: str, source: str, goal: str) -> None:
        self.obj, self.source, self.goal = obj, source, goal

    def searching_source(self) -> str:
        return f"The task has started and I am navigating to find the {self.source} where the {self.obj} is located."

    def closer_to_source(self) -> str:
        return f"The task has started and I am getting closer to the {self.source} where the {self.obj} is located."

    def picked(self) -> str:
        return f"The task has started and I have navigated to the {self.source} and picked up the {self.obj}."

    def searching_goal(self) -> str:
        return (f"The task has started and I have navigated to the {self.source} and picked up the {self.obj}, "
                f"I am navigating to find the {self.goal} where I should place {self.obj}.")

    def closer_to_goal(self) -> str:
        return (f"The task has started and I have navigated to the {self.source} and picked up the {self.obj}, "
                f"I am getting closer to the {self.goal} where I should place {self.obj}.")

    def placed(self) -> str:
        return f"As I have placed the {self.obj} on the {self.goal},I have finished all the task."


@dataclass
class Approach:
    """One planned approach: the tick states the follower will drive (`states[0]` is the start)
    and the Habitat-equivalent frames along them (`frames[i]` indexes `states`; the last is
    the arrival). `cursor` is the frame the robot stands at; `target` the point to reach."""
    phase: str
    states: list[BaseState]
    frames: list[int]
    target: np.ndarray
    cursor: int = 0

    @property
    def last(self) -> int:
        return len(self.frames) - 1

    def pose(self, frame: int) -> tuple[float, float, float]:
        s = self.states[self.frames[frame]]
        return (s.x, s.y, s.yaw)

    def remaining(self) -> int:
        return self.last - self.cursor

    def ticks_to(self, frame: int) -> list[BaseState]:
        """The tick states from the cursor (exclusive) to `frame` (inclusive)."""
        return self.states[self.frames[self.cursor] + 1:self.frames[frame] + 1]


def habitat_frames(states: list[BaseState]) -> list[int]:
    """The indices of `states` that stand for consecutive Habitat frames, counted back from the
    last (the arrival) one frame of motion apart; the first is always the start."""
    if len(states) <= 1:
        return [0]
    xy = np.array([(s.x, s.y) for s in states])
    yaw = np.unwrap(np.array([s.yaw for s in states]))
    step = np.maximum(np.hypot(*np.diff(xy, axis=0).T) / HABITAT_FRAME_M, np.abs(np.diff(yaw)) / HABITAT_FRAME_RAD)
    c = np.concatenate([[0.0], np.cumsum(step)])
    total = float(c[-1])
    picks = [len(states) - 1]
    for back in range(1, int(math.floor(total)) + 1):
        # the last tick at or before the mark: ticks without motion never make two frames
        i = int(np.searchsorted(c, total - back + 1e-9, side="right")) - 1
        if 0 <= i < picks[-1]:
            picks.append(i)
    if picks[-1] != 0:
        picks.append(0)
    return picks[::-1]


@dataclass
class ExpertState:
    """What the expert remembers between steps: which phases' searches were done."""
    searched: set[str] = field(default_factory=set)


@dataclass(frozen=True)
class View:
    """The current head-camera view, as the expert sees it (privileged: segmentation)."""
    depth: np.ndarray
    seg: np.ndarray
    camera_pose: np.ndarray


class Expert:
    """The expert of one episode in `sim`: `decide` states a step's ground truth from the
    current view; `drive` says how the expert itself would carry that step out."""

    def __init__(self, sim: Sim) -> None:
        self.sim = sim
        self.state = ExpertState()
        # Stretch jitter and place points are drawn from the episode's own stream.
        self.rng = np.random.default_rng(np.random.SeedSequence([EXPERT_SALT, SPLIT_SALT[sim.split], sim.seed]))
        pm = sim.premap()
        self.source_frame = pm.source_index
        self.goal_frame = pm.goal_index
        ep = sim.scene.episode
        self.object_id = ep.target_object_id
        self.goal_id = ep.goal_receptacle_id
        self.names = {"object": ep.object_name, "source": ep.source_name, "goal": ep.goal_name}
        self.history = History(ep.object_name, ep.source_name, ep.goal_name)
        # The head camera relative to the base with the head in its driving pose (as now):
        # where the camera will be at a pose the robot has not reached yet.
        self._base_camera = invert(planar_pose(*sim.base_pose())) @ sim.camera_pose()
        self.approach: Approach | None = None
        self.plan: tuple[str, int] | None = None       # the last decision: what `drive` does
        self._boxes: dict[str, tuple[float, ...] | None] = {}

    # --- the phase ----------------------------------------------------------
    def phase(self) -> str:
        """The phase the task is in (a search phase until its search was done)."""
        if self.sim.held_object != self.object_id:
            return SEARCH_SOURCE if SEARCH_SOURCE not in self.state.searched else NAV_SOURCE
        return SEARCH_GOAL if SEARCH_GOAL not in self.state.searched else NAV_GOAL

    def searched(self, phase: str) -> None:
        """The robot now stands where the phase's scene frame was taken."""
        self.state.searched.add(phase)
        self.approach = None

    # --- the decision -------------------------------------------------------
    def decide(self, view: View) -> GroundTruth:
        # what an arm-workspace export needs to count green points on (`_gt` adds them)
        self._boxes = {"object_box": self._body_box(view, self.object_id), "goal_box": self._body_box(view, self.goal_id)}
        phase = self.phase()
        h = self.history
        obj, src, goal = self.names["object"], self.names["source"], self.names["goal"]
        if phase in (SEARCH_SOURCE, SEARCH_GOAL):
            first = phase == SEARCH_SOURCE
            frame = self.source_frame if first else self.goal_frame
            self.plan = ("search", frame)
            if first:
                reasoning = (f"My history indicates that I am just beginning my task.Based on my task,I must first "
                             f"navigate to the {src} where the {obj} is located. In my current view, I can not see the "
                             f"{src}, so I need to search scene frames. In  Image-{frame}, I can see the {src}, so the "
                             f"Image-{frame} is what I should choose.")
                return self._gt("search_scene_frame", phase, frame=frame, reasoning=reasoning,
                                summary=h.searching_source(), history_next=h.searching_source())
            reasoning = (f"My history indicates that I have navigated to the {src} and picked up the {obj}.Based on my "
                         f"task,now I need to navigate to the {goal}.In my current view, I cannot see the {goal}, so I "
                         f"need to search scene frames. In scene Image-{frame}, I can see the {goal}, so the "
                         f"Image-{frame} is what I should choose.")
            return self._gt("search_scene_frame", phase, frame=frame, reasoning=reasoning,
                            summary=(f"The task has started and I have navigated to the {src} and picked up the "
                                     f"{obj}.I am navigating to find the {goal} where I should place {obj}."),
                            history_next=h.searching_goal())
        ap = self._approach_for(phase)
        to_source = phase == NAV_SOURCE
        if ap is None or ap.remaining() < ARRIVAL_FRAMES:
            return self._arrival(view, phase, ap)
        here = ap.cursor
        stretch = NAV_STRETCH_FRAMES + int(self.rng.integers(-NAV_STRETCH_JITTER, NAV_STRETCH_JITTER + 1))
        j = ap.last if here + stretch + END_SNAP_FRAMES >= ap.last else here + stretch
        uv = None
        for k in range(j, here, -1):                 # stepped back until it lies in the image
            x, y, _ = ap.pose(k)
            uvz = project((x, y, 0.0), self.sim.intrinsics, view.camera_pose)
            if uvz is not None:
                j, uv = k, uvz[:2]
                break
        if uv is None:       # nothing ahead in view (the way starts behind the robot)
            x, y, _ = ap.pose(j)
            uv = self._clamped_projection((x, y, 0.0), view.camera_pose)
        x, y, _ = ap.pose(j)
        box = self._square(uv, WAYPOINT_PX_AT_512)
        # the robot drives to the next sample: frame j, or, for the last stretch, the first
        # of the arrival frames
        self.plan = ("approach", min(j, ap.last - (ARRIVAL_FRAMES - 1)))
        where, where_box = (src, self._body_box(view, self.sim.scene.episode.source_receptacle_id)) if to_source \
            else (goal, self._body_box(view, self.goal_id))
        pos_where = _position_words(where_box) if where_box is not None else "center"
        pos_nav = _position_words(box) if box is not None else "center"
        arrival = self._arrival_texts(view, to_source)
        if to_source:
            reasoning = (f"I need to navigate to the {src} where the {obj} is located, pick the {obj} up,navigate to "
                         f"the {goal} and place the {obj}.My history indicates that I am searching for the {src} to "
                         f"pick the {obj}, so I must continue to navigate to the {src} where the {obj} is located. "
                         f"In my current view, I can see that the {src} is located on the {pos_where} of the image.As "
                         f"I am not close enough to attach the object,I need to continue to navigate to the navigable "
                         f"area which is closer to {obj}.I can determine that the ground in the {pos_nav} of the image "
                         f"is a navigable area.")
            summary = h.closer_to_source()
        else:
            reasoning = (f"Based on my task,I need to navigate to the {src} where the {obj} is located, pick the {obj} "
                         f"up,navigate to the {goal} and place the {obj}.My history indicates that I have picked up "
                         f"{obj} and am searching for the {goal}.I must continue to navigate to the {goal} and place "
                         f"{obj}. In my current view, I can see that the {goal} is located on the {pos_where} of the "
                         f"image.As I am not close enough to attach the {goal},I need to get closer to it.I can "
                         f"determine that the ground in the {pos_nav} of the image is a navigable area.")
            summary = (f"The task has started and I have navigated to the {src} and picked up the {obj}.I am getting "
                       f"closer to the {goal} where I should place {obj}.")
        arm_nav = (reasoning.replace("As I am not close enough to attach the object,I need to continue to navigate to "
                                     f"the navigable area which is closer to {obj}.",
                                     "As there is not green point on the objects,I need to continue to navigate to the "
                                     f"navigable area which is closer to the {src}.")
                   .replace(f"As I am not close enough to attach the {goal},",
                            f"As there are not enough green points on the {goal},"))
        # the arm-workspace variant's texts: this answer's, and the pick / place answer an
        # export gives this frame when green points already lie on the target
        arm = {"reasoning_arm": arm_nav, "reasoning_arm_arrival": arrival,
               "summarization_arm_arrival": h.picked() if to_source else h.placed()}
        return self._gt("nav_to_point", phase, box=box, point=(x, y, 0.0), reasoning=reasoning, summary=summary,
                        history_next=h.closer_to_source() if to_source else h.closer_to_goal(), arm=arm)

    def _arrival_texts(self, view: View, to_source: bool, box: tuple[float, ...] | None = None,
                       arm: bool = True) -> str:
        """The pick (or place) reasoning for the current view, in the authors' words: the
        arm-workspace variant's (it names the green points) or the head-camera one's; `box`
        the label's box (default: the target's visible one)."""
        obj, src, goal = self.names["object"], self.names["source"], self.names["goal"]
        src_box = self._body_box(view, self.sim.scene.episode.source_receptacle_id)
        box = box if box is not None else self._boxes.get("object_box" if to_source else "goal_box")
        pos_src = _position_words(src_box) if src_box is not None else "center"
        pos_box = _position_words(box) if box is not None else "center"
        if to_source:
            why = (f"there are some green points on the {obj},so it is close enough for my arm to pick it up" if arm
                   else f"it is close enough for my arm to pick {obj} up")
            return (f"Based on my task,I need to navigate to the {src} where the {obj} is located, pick the {obj} "
                    f"up,navigate to the {goal} and place the {obj}.My history indicates that I am getting closer "
                    f"to the {src} where the {obj} is located. In my current view, I can see that the {src} is "
                    f"located on the {pos_src} of the image, and I can find that the {obj} is located on the "
                    f"{pos_box} of the image.The most important is {why}.Therefore, I need to pick up the {obj}")
        why = (f"As there are several green points on the {goal},it is close enough for me to place {obj}" if arm
               else f"Besides,it is close enough to the {goal} for me to place {obj}")
        return (f"Based on my task,I need to navigate to the {src} where the {obj} is located, pick the {obj} up,"
                f"navigate to the {goal} and place the {obj}.My history indicates that the I have picked up "
                f"{obj} and am getting closer to the {goal}. In my current view, I can see that the {goal} is "
                f"located on the {pos_box} of the image.{why}.Therefore, I need to place the {obj} on the {goal}")

    def _arrival(self, view: View, phase: str, ap: Approach | None) -> GroundTruth:
        """A pick / place sample: the last two approach frames and the arrival frame."""
        h = self.history
        to_source = phase == NAV_SOURCE
        kind = PICK if to_source else PLACE
        arrived = ap is None or ap.remaining() == 0
        self.plan = ("manipulate", 0) if arrived else ("approach", (ap.cursor + 1) if ap is not None else 0)
        target = (self.sim.object_position() if to_source
                  else (ap.target if ap is not None else self._goal_point_near_base()))
        box = self._boxes["object_box" if to_source else "goal_box"]     # seen by `decide`
        if box is None:            # not in view: where it is, clamped into the image
            box = self._square(self._clamped_projection(target, view.camera_pose), WAYPOINT_PX_AT_512)
        if kind == PICK:
            return self._gt("pick", PICK, box=box, point=tuple(target), reasoning=self._arrival_texts(view, True, box, arm=False),
                            summary=h.picked(), history_next=h.picked() if arrived else h.closer_to_source(),
                            arm={"reasoning_arm": self._arrival_texts(view, True, box, arm=True)})
        return self._gt("place", PLACE, box=box, point=tuple(target), reasoning=self._arrival_texts(view, False, box, arm=False),
                        summary=h.placed(), history_next=h.placed() if arrived else h.closer_to_goal(),
                        arm={"reasoning_arm": self._arrival_texts(view, False, box, arm=True)})

    def _gt(self, action: str, phase: str, *, box=None, frame=None, point=None, reasoning: str = "",
            summary: str = "", history_next: str = "", arm: dict[str, str] | None = None) -> GroundTruth:
        pt = None if point is None else _rounded_xyz(point)
        boxes = {k: None if b is None else list(_units(b)) for k, b in self._boxes.items()}
        return GroundTruth(action, box=None if box is None else _units(box), frame=frame, point=pt,
                           extra={"phase": phase, "reasoning": reasoning, "summarization": summary,
                                  "history_next": history_next, **boxes, **(arm or {})})

    # --- carrying a decision out, as the expert would ---------------------------
    def drive(self) -> tuple[str, list[BaseState] | np.ndarray | int | None]:
        """How the expert carries out its last decision: ("turn", tick states to drive) for a
        search, ("approach", tick states to drive), ("pick", object point) or ("place", place
        point)."""
        if self.plan is None:
            return ("none", None)
        what, arg = self.plan
        if what == "search":
            # As the authors' data: the search is labelled with the frame, but the expert does
            # not drive to that frame's pose; it sets off on its approach from here and its
            # samples start once the receptacle is in sight (their "turn" phase, `_sets_off`).
            self.searched(SEARCH_SOURCE if self.phase() == SEARCH_SOURCE else SEARCH_GOAL)
            ap = self.approach = self._plan_approach(self.phase(), here_ok=False)
            if ap is None:
                return ("turn", [])
            first = self._sets_off(ap)
            ticks = ap.ticks_to(first)
            ap.cursor = first
            return ("turn", ticks)
        ap = self.approach
        if what == "approach" and ap is not None:
            ticks = ap.ticks_to(arg)
            ap.cursor = arg
            return ("approach", ticks)
        if self.phase() == NAV_SOURCE:
            return ("pick", self.sim.object_position())
        return ("place", self._place_point())

    def _sets_off(self, ap: Approach) -> int:
        """Where the approach's samples start, as the authors' phases change: the first frame
        at which the base moves on and the phase's receptacle fills more than
        `IN_SIGHT_PX_AT_512` of the view (before it, their "turn" phase: no sample); the
        last frame that still leaves one navigation sample when it never does."""
        latest = ap.last - ARRIVAL_FRAMES
        if latest <= 0:
            return 0
        rid = (self.sim.scene.episode.source_receptacle_id if ap.phase == NAV_SOURCE else self.goal_id)
        w, h = self._size()
        need = IN_SIGHT_PX_AT_512 * w * h / 512 ** 2

        def moving(f: int) -> bool:
            a, b = ap.states[ap.frames[f]], ap.states[ap.frames[f + 1]]
            return math.hypot(b.x - a.x, b.y - a.y) > SETS_OFF_M / 10

        def in_sight(f: int) -> bool:
            there = planar_pose(*ap.pose(f)) @ self._base_camera
            ys, xs = np.nonzero(self.sim.camera.render(there).seg == rid)
            return len(xs) > 0 and float((xs.max() - xs.min() + 1) * (ys.max() - ys.min() + 1)) > need

        # never the search's own frame (their first phase change comes after it)
        f = next((g for g in range(1, latest + 1) if moving(g)), latest)
        coarse = None
        for g in range(f, latest + 1, SIGHT_STRIDE):       # a receptacle once in sight stays so
            if moving(g) and in_sight(g):
                coarse = g
                break
        if coarse is None:
            return latest
        for g in range(max(f, coarse - SIGHT_STRIDE + 1), coarse):
            if moving(g) and in_sight(g):
                return g
        return coarse

    # --- planning -----------------------------------------------------------------
    def _approach_for(self, phase: str) -> Approach | None:
        ap = self.approach
        if ap is not None and ap.phase == phase:
            x, y, yaw = self.sim.base_pose()
            px, py, pyaw = ap.pose(ap.cursor)
            if abs(x - px) <= POSE_TOL and abs(y - py) <= POSE_TOL and abs(_angle(yaw - pyaw)) <= POSE_TOL:
                return ap
        self.approach = self._plan_approach(phase)
        return self.approach

    def _plan_approach(self, phase: str, here_ok: bool = True) -> Approach | None:
        """One base path to a stand pose in reach of the target, facing it, from which the
        target is seen; the first band whose stand passes those checks, else the first plan.
        `here_ok`: a robot already in reach, seeing the target, has arrived (a model drove it
        there); the expert's own approach after a search always drives to its stand."""
        sim = self.sim
        start = sim.base_pose()
        to_source = phase == NAV_SOURCE
        body = self.object_id if to_source else self.goal_id
        target = sim.object_position() if to_source else self._goal_point_near_base()
        if (here_ok and sim.base_distance_to(target) <= MANIP_REACH_M
                and reach_check(sim.robot, np.asarray(target) + (0.0, 0.0, 0.05))[0]
                and self._seen_from(start, body)):
            # already in reach and facing it (a model drove here): the arrival is now
            here = BaseState(0, float(start[0]), float(start[1]), float(start[2]), 0.0, 0.0)
            return Approach(phase, [here], [0], np.asarray(target, float))
        fallback = None
        for lo, pref, hi in STAND_BANDS:
            plan = sim.planner.plan_to_point(start, target, lo, pref, hi)
            if not plan.ok or plan.goal is None:
                continue
            stand = plan.goal
            aim = self._goal_point_near(stand[:2]) if not to_source else target
            good = (plan.within_reach and reach_check(sim.robot, np.asarray(aim) + (0.0, 0.0, 0.05), stand)[0]
                    and self._seen_from(stand, body))
            if good or fallback is None:
                ghost = GhostBase(*start)
                states = [BaseState(0, float(start[0]), float(start[1]), ghost.base_pose.yaw, 0.0, 0.0)]
                states += list(follow_path(ghost, plan, 0, sim.tick_hz))
                ap = Approach(phase, states, habitat_frames(states), np.asarray(aim, float))
                if good:
                    return ap
                fallback = ap
        return fallback

    def _seen_from(self, stand: tuple[float, float, float], body: int) -> bool:
        there = planar_pose(*stand) @ self._base_camera
        seg = self.sim.camera.render(there).seg
        return int(np.count_nonzero(seg == body)) >= self._min_px()

    # --- perception (privileged) ----------------------------------------------
    def _min_px(self) -> int:
        w, h = self._size()
        return max(4, round(MIN_VISIBLE_PX * w * h / 512 ** 2))

    def _body_box(self, view: View, body_id: int) -> tuple[float, ...] | None:
        """The 0–1000 box of a body's visible pixels (clipped to the image), None when too
        little of it is in view."""
        ys, xs = np.nonzero(view.seg == body_id)
        if len(xs) < self._min_px():
            return None
        # pixel (u, v) covers [u, u + 1) × [v, v + 1)
        return box_from_pixels([(float(xs.min()), float(ys.min())), (float(xs.max()) + 1.0, float(ys.max()) + 1.0)],
                               self._size())

    def _goal_point_near_base(self, inset: float = 0.1) -> np.ndarray:
        x, y, _ = self.sim.base_pose()
        return self._goal_point_near((x, y), inset)

    def _goal_point_near(self, xy, inset: float = 0.1) -> np.ndarray:
        """The point of the goal's top surface nearest map point `xy`, inset from its edges."""
        surf = self.sim.scene.surfaces[self.goal_id]
        cx, cy = surf.center[0], surf.center[1]
        px = float(np.clip(xy[0], min(surf.xmin + inset, cx), max(surf.xmax - inset, cx)))
        py = float(np.clip(xy[1], min(surf.ymin + inset, cy), max(surf.ymax - inset, cy)))
        return np.array([px, py, surf.z])

    def _place_point(self, inset: float = 0.12, spacing: float = 0.08) -> np.ndarray:
        """Where the arrival frame's place puts the object: a point of the goal's top in reach,
        drawn among those; the top's point nearest the base when none is."""
        surf = self.sim.scene.surfaces[self.goal_id]
        xs = np.arange(surf.xmin + inset, surf.xmax - inset + 1e-9, spacing) if surf.xmax - surf.xmin > 2 * inset \
            else np.array([surf.center[0]])
        ys = np.arange(surf.ymin + inset, surf.ymax - inset + 1e-9, spacing) if surf.ymax - surf.ymin > 2 * inset \
            else np.array([surf.center[1]])
        near = self._goal_point_near_base(inset)
        cand = [np.array([x, y, surf.z]) for x in xs for y in ys]
        good = [c for c in cand if reach_check(self.sim.robot, c + (0.0, 0.0, 0.05))[0]
                and np.hypot(*(c[:2] - near[:2])) <= 0.35]
        if good:
            return good[int(self.rng.integers(len(good)))]
        return near

    def _size(self) -> tuple[int, int]:
        k = self.sim.intrinsics
        return k.width, k.height

    def _clamped_projection(self, point, camera_pose: np.ndarray) -> tuple[float, float]:
        """Where a map point falls on the image, clamped into it (one behind the camera is
        clamped along the direction it lies in), as the authors clamp their labels."""
        k = self.sim.intrinsics
        t = np.asarray(camera_pose, float)
        x, y, z = t[:3, :3].T @ (np.asarray(point, float)[:3] - t[:3, 3])
        z = max(float(z), 1e-3)
        u = k.fx * x / z + k.cx
        v = k.fy * y / z + k.cy
        return float(np.clip(u, 0, k.width - 1)), float(np.clip(v, 0, k.height - 1))

    def _square(self, uv: tuple[float, float], px_at_512: float) -> tuple[float, ...] | None:
        w, h = self._size()
        half = px_at_512 * w / 512 / 2
        u, v = float(np.clip(uv[0], 0, w - 1)), float(np.clip(uv[1], 0, h - 1))
        pts = np.array([[u - half, v - half], [u + half, v + half]])
        pts[:, 0] = np.clip(pts[:, 0], 0, w)
        pts[:, 1] = np.clip(pts[:, 1], 0, h)
        return box_from_pixels(pts, (w, h))


def _units(box) -> tuple[float, float, float, float]:
    """A 0–1000 box in whole units, as a label writes it (the oracle answers it exactly)."""
    x1, y1, x2, y2 = (min(max(float(round(float(v))), 0.0), 1000.0) for v in box)
    if x2 <= x1:                       # never empty: one unit wide, inside the image
        x1, x2 = min(x1, 999.0), min(x1, 999.0) + 1.0
    if y2 <= y1:
        y1, y2 = min(y1, 999.0), min(y1, 999.0) + 1.0
    return (x1, y1, x2, y2)


def _position_words(box: tuple[float, ...]) -> str:
    """Where a 0–1000 box's centre lies in the image, in the authors' words (thirds)."""
    cx, cy = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
    horizontal = "left" if cx < 1000 / 3 else "right" if cx > 2000 / 3 else "center"
    vertical = "top" if cy < 1000 / 3 else "bottom" if cy > 2000 / 3 else "center"
    return "center" if horizontal == vertical == "center" else f"{vertical} {horizontal}"


def _angle(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def _rounded_xyz(point: Point) -> tuple[float, float, float]:
    """A ground-truth point: its x, y, z rounded to the micrometre."""
    x, y, z = as_xyz(point)
    return (round(x, 6), round(y, 6), round(z, 6))
