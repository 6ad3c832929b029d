"""Our Fetch model: kinematics equal to the published description, FK, tf, kinematic base."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from recorders.pybullet_fetch.robot import (
    ARM_JOINTS,
    JOINT_STATE_NAMES,
    MAX_ANGULAR_VELOCITY,
    MAX_LINEAR_VELOCITY,
    URDF_PATH,
    WHEEL_RADIUS,
    FetchRobot,
    parse_urdf_joints,
)

REFERENCE = Path(__file__).resolve().parents[1].parent / "shared" / "reference" / "fetch.urdf"

REQUIRED_JOINTS = (
    "torso_lift_joint", "head_pan_joint", "head_tilt_joint", *ARM_JOINTS, "l_gripper_finger_joint",
    "r_gripper_finger_joint", "gripper_axis", "head_camera_joint", "head_camera_rgb_joint",
    "head_camera_rgb_optical_joint", "head_camera_depth_joint", "head_camera_depth_optical_joint",
)
REQUIRED_LINKS = (
    "base_link", "torso_lift_link", "head_pan_link", "head_tilt_link", "shoulder_pan_link",
    "shoulder_lift_link", "upperarm_roll_link", "elbow_flex_link", "forearm_roll_link", "wrist_flex_link",
    "wrist_roll_link", "gripper_link", "l_gripper_finger_link", "r_gripper_finger_link", "head_camera_link",
    "head_camera_rgb_frame", "head_camera_rgb_optical_frame", "head_camera_depth_frame",
    "head_camera_depth_optical_frame",
)


@pytest.fixture(scope="module")
def robot():
    cid = p.connect(p.DIRECT)
    yield FetchRobot(cid)
    p.disconnect(cid)


# ---- the model file ---------------------------------------------------------------------------
def test_model_uses_primitive_shapes_only():
    root = ET.parse(URDF_PATH).getroot()
    assert not list(root.iter("mesh"))
    shapes = {g.tag for geom in root.iter("geometry") for g in geom}
    assert shapes <= {"box", "cylinder", "sphere"}
    links = {link.get("name") for link in root.iter("link")}
    assert set(REQUIRED_LINKS) <= links


@pytest.mark.skipif(not REFERENCE.exists(), reason="../shared/reference/fetch.urdf is absent")
def test_joints_equal_the_reference_description():
    ours = parse_urdf_joints(URDF_PATH)
    ref = parse_urdf_joints(REFERENCE)
    assert set(REQUIRED_JOINTS) <= set(ours)
    missing = set(ref) - set(ours)
    assert not missing, f"joints of the reference absent from our model: {sorted(missing)}"
    for name, r in ref.items():
        o = ours[name]
        assert (o.type, o.parent, o.child) == (r.type, r.parent, r.child), name
        assert np.allclose(o.xyz, r.xyz, atol=1e-12), name
        assert np.allclose(o.rpy, r.rpy, atol=1e-12), name
        if r.type != "fixed":
            assert np.allclose(o.axis, r.axis, atol=1e-12), name
        for attr in ("lower", "upper", "velocity", "effort"):
            assert getattr(o, attr) == getattr(r, attr), (name, attr)


def test_joint_names_map_to_pybullet_indices(robot):
    for name in REQUIRED_JOINTS:
        i = robot.joint_index[name]
        assert p.getJointInfo(robot.body_id, i, physicsClientId=robot.client)[1].decode() == name
    for link in REQUIRED_LINKS:
        assert link in robot.link_index
    assert set(JOINT_STATE_NAMES) == set(robot.dof_joints)


# ---- kinematics --------------------------------------------------------------------------------
def test_camera_frame_pose_is_sane(robot):
    robot.set_base_pose(0.0, 0.0, 0.0)
    robot.set_joint_positions({"torso_lift_joint": 0.0, "head_pan_joint": 0.0, "head_tilt_joint": 0.0})
    t = robot.camera_pose()
    # translation: sum of the joint origins base → torso → pan → tilt → camera → rgb frame
    assert np.allclose(t[:3, 3], [-0.086875 + 0.053125 + 0.14253 + 0.055, 0.02,
                                  0.37743 + 0.603001417713939 + 0.057999 + 0.0225], atol=1e-6)
    # optical frame: z forward (+x of the base), x right (−y), y down (−z)
    assert np.allclose(t[:3, 2], [1, 0, 0], atol=1e-6)
    assert np.allclose(t[:3, 0], [0, -1, 0], atol=1e-6)
    assert np.allclose(t[:3, 1], [0, 0, -1], atol=1e-6)
    # the torso lifts the camera; tilting down looks down; panning left looks left
    robot.set_joint_positions({"torso_lift_joint": 0.3, "head_tilt_joint": 0.5, "head_pan_joint": 0.4})
    t2 = robot.camera_pose()
    assert t2[2, 3] > t[2, 3] + 0.25
    assert t2[2, 2] < -0.4 and t2[1, 2] > 0.2
    # base pose moves everything rigidly
    robot.set_base_pose(2.0, -1.0, math.pi / 2)
    t3 = robot.camera_pose()
    assert t3[0, 3] == pytest.approx(2.0 - t2[1, 3], abs=1e-6)
    assert t3[1, 3] == pytest.approx(-1.0 + t2[0, 3], abs=1e-6)


def test_tf_chain_matches_pybullet_forward_kinematics(robot):
    rng = np.random.default_rng(0)
    for _ in range(5):
        robot.set_base_pose(*rng.uniform(-3, 3, 2), rng.uniform(-math.pi, math.pi))
        q = {}
        for n in robot.dof_joints:
            lo, hi = robot.limits(n)
            lo, hi = (max(lo, -3.0), min(hi, 3.0))
            q[n] = float(rng.uniform(lo, hi))
        robot.set_joint_positions(q)
        for link in ("head_camera_rgb_optical_frame", "head_camera_depth_optical_frame", "gripper_link",
                     "l_gripper_finger_link"):
            chain = robot.tf_chain(link)
            assert np.allclose(robot.compose(chain), robot.link_pose(link), atol=1e-6), link


def test_tf_edges_cover_the_camera_and_arm_chains(robot):
    chain = robot.tf_chain()
    assert [(e.parent, e.child) for e in chain] == [
        ("map", "odom"), ("odom", "base_link"), ("base_link", "torso_lift_link"),
        ("torso_lift_link", "head_pan_link"), ("head_pan_link", "head_tilt_link"),
        ("head_tilt_link", "head_camera_link"), ("head_camera_link", "head_camera_rgb_frame"),
        ("head_camera_rgb_frame", "head_camera_rgb_optical_frame")]
    arm = [e.child for e in robot.arm_chain()]
    assert arm == ["torso_lift_link", "shoulder_pan_link", "shoulder_lift_link", "upperarm_roll_link",
                   "elbow_flex_link", "forearm_roll_link", "wrist_flex_link", "wrist_roll_link", "gripper_link"]
    children = [e.child for e in robot.tf_dynamic()] + [e.child for e in robot.tf_static()]
    assert len(children) == len(set(children))          # a tree: each frame has one parent
    assert set(REQUIRED_LINKS) - {"base_link"} <= set(children)
    for e in robot.tf_static() + robot.tf_dynamic():
        assert e.matrix.shape == (4, 4)
        assert np.allclose(e.matrix[:3, :3] @ e.matrix[:3, :3].T, np.eye(3), atol=1e-9)
        x, y, z, w = e.quaternion
        assert x * x + y * y + z * z + w * w == pytest.approx(1.0)


def test_joint_positions_are_clamped_and_reported(robot):
    robot.set_joint_positions({"torso_lift_joint": 2.0, "head_tilt_joint": -5.0, "upperarm_roll_joint": 4.0})
    q = robot.joint_positions()
    assert q["torso_lift_joint"] == pytest.approx(0.38615)
    assert q["head_tilt_joint"] == pytest.approx(-0.76)
    assert q["upperarm_roll_joint"] == pytest.approx(4.0)          # continuous: no limits
    assert q["bellows_joint"] == q["torso_lift_joint"]
    js = robot.joint_state()
    assert js.names == JOINT_STATE_NAMES and len(js.positions) == len(js.velocities) == 15
    assert js.as_dict()["torso_lift_joint"] == pytest.approx(0.38615)


# ---- kinematic base ------------------------------------------------------------------------------
def test_base_velocity_is_clamped_and_integrated(robot):
    robot.set_base_pose(0.0, 0.0, 0.0)
    v, w = robot.apply_base_velocity(5.0, -9.0, 0.1)
    assert (v, w) == (MAX_LINEAR_VELOCITY, -MAX_ANGULAR_VELOCITY)
    assert MAX_LINEAR_VELOCITY == 1.0 and MAX_ANGULAR_VELOCITY == 1.7
    robot.set_base_pose(0.0, 0.0, 0.0)
    wheel0 = robot.joint_state().as_dict()["l_wheel_joint"]
    for _ in range(10):
        robot.apply_base_velocity(0.5, 0.0, 0.1)
    b = robot.base_pose
    assert (b.x, b.y, b.yaw) == pytest.approx((0.5, 0.0, 0.0), abs=1e-9)
    # wheels turn forward by distance / radius, at speed / radius
    js = robot.joint_state().as_dict()
    assert math.remainder(js["l_wheel_joint"] - wheel0 - 0.5 / WHEEL_RADIUS, 2 * math.pi) == pytest.approx(0, abs=1e-6)
    vel = dict(zip(robot.joint_state().names, robot.joint_state().velocities))
    assert vel["l_wheel_joint"] == pytest.approx(0.5 / WHEEL_RADIUS)
    # a quarter circle of radius 1 m
    robot.set_base_pose(0.0, 0.0, 0.0)
    for _ in range(100):
        robot.apply_base_velocity(math.pi / 2 / 10, math.pi / 2 / 10, 0.1)
    b = robot.base_pose
    assert (b.x, b.y, b.yaw) == pytest.approx((1.0, 1.0, math.pi / 2), abs=1e-9)
    # the base link stays on the floor, and PyBullet agrees with the kinematic state
    assert np.allclose(robot.link_pose("base_link")[:3, 3], [1.0, 1.0, 0.0])
    pos, _ = p.getBasePositionAndOrientation(robot.body_id, physicsClientId=robot.client)
    assert np.allclose(pos, [1.0, 1.0, 0.0], atol=1e-9)
    robot.stop_base()
    assert not robot.joint_state().velocities.any()
