"""The PyBullet Fetch simulator's physical layer: robot model, scenes, sensors, pre-mapping
and planners, tied together by :class:`Sim`.

Modules: `robot` (our primitive-shape Fetch, kinematic base, FK and tf), `scenes` (seeded
procedural homes, object/scene splits, episode specs), `sensors` (head-camera RGB, depth,
segmentation), `occupancy` (2-D grid), `premap` (the 8 scene frames), `planning` (A*, path
following, IK, suction grasp), `sim` (the facade).
"""

from importlib import import_module as _import_module

from .quiet import quiet_fds as _quiet_fds

with _quiet_fds():   # pybullet prints its build time on stdout when first imported: import it quietly once
    _import_module("pybullet")

from .planning import BasePlan, BaseState, ManipulationResult
from .premap import Premap, SceneFrame
from .robot import FetchRobot, JointState, TfEdge
from .scenes import (
    OBJECT_CATALOGUE,
    RECEPTACLE_KINDS,
    Scene,
    generate_layout,
    make_scene,
)
from .sim import Sim

__all__ = [
    "BasePlan", "BaseState", "FetchRobot", "JointState", "ManipulationResult", "OBJECT_CATALOGUE",
    "Premap", "RECEPTACLE_KINDS", "Scene", "SceneFrame", "Sim", "TfEdge", "generate_layout", "make_scene",
]
