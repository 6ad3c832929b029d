"""Position-based planners of the simulator: base navigation, arm motion, suction grasp.

* **Base** (`nav`, `follow`): A* on the occupancy grid inflated by the robot radius
  (8-connected, with a clearance cost that keeps the path off the walls), a line-of-sight
  shortcut pass, and a goal chooser that picks a free pose within reach of a target point,
  facing it. The follower drives the planned path at a fixed tick with a differential-drive
  controller whose (v, ω) stay within Fetch's limits (1.0 m/s, 1.7 rad/s) and acceleration
  limits, and yields the base state every tick.
* **Arm** (`arm`): inverse kinematics with PyBullet's null-space solver on the torso + 7-DOF
  arm (gripper pointing down first, position-only as a fallback), a reach pre-check, and
  cosine-smoothed joint trajectories sampled at the tick. Targets out of reach give a failed
  result with a reason — never an exception.
* **Grasp** (`grasp`): suction as in HomeRobot — the nearest object within the grasp radius of
  the end effector (0.15 m strict, 0.8 m lenient) is snapped under the gripper and held by a
  fixed constraint (and carried kinematically); place releases it over the target and sets it
  down on the surface below.

`ticks` holds the control tick they share. Nothing here reads a clock: callers pass the start
time and get stamped states back.
"""

from .arm import (
    ARM_CHAIN,
    ARM_REACH,
    READY_ARM,
    ArmTrajectory,
    IkResult,
    execute_trajectory,
    interpolate,
    reach_check,
    solve_ik,
)
from .follow import (
    MAX_ANGULAR_ACCEL,
    MAX_LINEAR_ACCEL,
    BaseState,
    GhostBase,
    follow_path,
)
from .grasp import (
    CARRY_ARM,
    LENIENT_GRASP_RADIUS,
    MANIP_STAGES,
    STRICT_GRASP_RADIUS,
    UNFOLD_ARM,
    ManipulationResult,
    Manipulator,
    nearest_object,
)
from .nav import FLOOR_GOAL_TOLERANCE_M, BasePlan, BasePlanner
from .ticks import DEFAULT_TICK_HZ, tick_ns

__all__ = [
    "ARM_CHAIN", "ARM_REACH", "ArmTrajectory", "BasePlan", "BasePlanner", "BaseState", "CARRY_ARM",
    "DEFAULT_TICK_HZ", "FLOOR_GOAL_TOLERANCE_M", "IkResult", "LENIENT_GRASP_RADIUS", "MANIP_STAGES",
    "MAX_ANGULAR_ACCEL", "MAX_LINEAR_ACCEL", "ManipulationResult", "Manipulator", "READY_ARM",
    "STRICT_GRASP_RADIUS", "UNFOLD_ARM", "execute_trajectory", "follow_path", "GhostBase", "interpolate",
    "nearest_object", "reach_check", "solve_ik", "tick_ns",
]
