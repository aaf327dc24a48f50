"""Robot models: a URDF loaded into Pinocchio, its joints and limits, named configurations, and
serial chains (the torso and arm of the Fetch) as models of their own.

Configurations are one number per joint (radians or metres) in the model's joint order
(:attr:`RobotModel.joint_names`, Pinocchio's depth-first order, not the URDF's). Pinocchio
gives a continuous joint two coordinates (cos, sin); to keep one number per joint the URDF is
rewritten before loading: every ``continuous`` joint becomes ``revolute`` with limits
[-pi, pi], which loses nothing (a revolute joint is 2 pi-periodic, and [-pi, pi] holds every
angle once) and is how inverse kinematics bounds them. :meth:`RobotModel.wrap` maps measured
angles outside the limits (a real Fetch reports its roll joints unwrapped) back inside.
``<safety_controller>`` tags are dropped from the rewritten text too (TRAC-IK would read every
limit as ~0 with them).

The Fetch (``robot/fetch/fetch.urdf``, see robot/fetch/README.md): :func:`load_fetch`, its
joint groups, and the tuck pose. No pybullet here.
"""

from __future__ import annotations

import functools
import math
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from gtsam_ip.errors import ConfigError, InputError
from gtsam_ip.geometry import inv_T
from gtsam_ip.paths import ROBOT_DIR

FETCH_DIR = ROBOT_DIR / "fetch"
FETCH_URDF = FETCH_DIR / "fetch.urdf"
FETCH_COLLISION_PAIRS = FETCH_DIR / "collision_pairs.yaml"

FETCH_BASE_FRAME = "base_link"
FETCH_GRIPPER_FRAME = "gripper_link"
FETCH_CAMERA_FRAME = "head_camera_rgb_optical_frame"
FETCH_DEPTH_CAMERA_FRAME = "head_camera_depth_optical_frame"

#: The chain the IK moves, base to tip: the torso lift and the 7 arm joints.
FETCH_ARM_JOINTS = (
    "torso_lift_joint",
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "upperarm_roll_joint",
    "elbow_flex_joint",
    "forearm_roll_joint",
    "wrist_flex_joint",
    "wrist_roll_joint",
)
FETCH_HEAD_JOINTS = ("head_pan_joint", "head_tilt_joint")
FETCH_GRIPPER_JOINTS = ("l_gripper_finger_joint", "r_gripper_finger_joint")

#: Fetch's tuck pose (the arm folded beside the base, out of the head camera's view), the
#: values of the vendor's tuck_arm script. The torso is not part of it: the head camera, and so
#: the scene's viewpoint, moves with the torso.
FETCH_TUCK_ARM = {
    "shoulder_pan_joint": 1.32,
    "shoulder_lift_joint": 1.40,
    "upperarm_roll_joint": -0.2,
    "elbow_flex_joint": 1.72,
    "forearm_roll_joint": 0.0,
    "wrist_flex_joint": 1.66,
    "wrist_roll_joint": 0.0,
}

_REVOLUTE_JOINTS = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")
_PRISMATIC_JOINTS = (
    "JointModelPX",
    "JointModelPY",
    "JointModelPZ",
    "JointModelPrismaticUnaligned",
)


def bounded_urdf(path: str | Path) -> tuple[str, tuple[str, ...]]:
    """The URDF's text with continuous joints made revolute on [-pi, pi] and
    ``<safety_controller>`` tags removed; and the names of the joints that were continuous.

    Raises InputError when the file is missing or not a URDF.
    """
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except FileNotFoundError:
        raise InputError(path, "no such URDF file") from None
    except (OSError, ET.ParseError) as exc:
        raise InputError(path, f"cannot read the URDF ({exc})") from None
    if root.tag != "robot":
        raise InputError(path, f"not a URDF: the root element is <{root.tag}>, not <robot>")
    continuous = []
    for joint in root.iter("joint"):
        for tag in joint.findall("safety_controller"):
            joint.remove(tag)
        if joint.get("type") == "continuous":
            joint.set("type", "revolute")
            limit = joint.find("limit")
            if limit is None:
                limit = ET.SubElement(joint, "limit", effort="0", velocity="0")
            limit.set("lower", repr(-math.pi))
            limit.set("upper", repr(math.pi))
            continuous.append(joint.get("name", ""))
    return ET.tostring(root, encoding="unicode"), tuple(continuous)


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A robot loaded from a URDF: Pinocchio's kinematic model and its joints.

    ``model`` is shared by everything built on this object: treat it as read-only.
    """

    urdf_path: Path
    urdf_xml: str  # the rewritten text Pinocchio loaded (see the module docstring)
    model: pin.Model
    joint_names: tuple[str, ...]
    lower: np.ndarray  # (n,) lower limits, metres or radians
    upper: np.ndarray  # (n,) upper limits
    revolute: np.ndarray  # (n,) bool: revolute (2 pi-periodic) joints; the others are prismatic
    continuous: tuple[str, ...]  # joints that are continuous in the URDF
    link_names: tuple[str, ...]  # the URDF's links, in the model's frame order
    #: The URDF's joint tree: (joint name, URDF joint type, parent link, child link), in file
    #: order; what robot_state_publisher turns into /tf (moving joints) and /tf_static (fixed).
    link_tree: tuple[tuple[str, str, str, str], ...] = ()

    @property
    def n(self) -> int:
        """Number of joints (= configuration size)."""
        return len(self.joint_names)

    @property
    def root_frame(self) -> str:
        """The URDF's root link: the frame every ``T_base_*`` of this model is expressed in."""
        return self.link_names[0]

    def joint_index(self, name: str) -> int:
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise ConfigError(
                f"joint {name!r} is not in {self.urdf_path.name} (joints: {list(self.joint_names)})"
            ) from None

    def frame_id(self, name: str) -> int:
        """Pinocchio's id of a frame (a link, or a joint's frame) by name."""
        if not self.model.existFrame(name):
            raise ConfigError(
                f"frame {name!r} is not in {self.urdf_path.name} (links: {list(self.link_names)})"
            )
        return self.model.getFrameId(name)

    def check(self, q: Iterable[float]) -> np.ndarray:
        """``q`` as a float64 (n,) array; ValueError on a wrong size or a non-finite value."""
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (self.n,):
            raise ValueError(f"configuration must have shape ({self.n},), got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise ValueError(f"configuration has non-finite values: {q}")
        return q

    def neutral(self) -> np.ndarray:
        """Every joint at zero, or at its nearest limit when zero is outside its range."""
        return np.clip(np.zeros(self.n), self.lower, self.upper)

    def configuration(
        self, values: Mapping[str, float], base: np.ndarray | None = None
    ) -> np.ndarray:
        """A configuration with the named joints set to ``values`` and the others from ``base``
        (default :meth:`neutral`)."""
        q = self.neutral() if base is None else self.check(base).copy()
        for name, value in values.items():
            q[self.joint_index(name)] = float(value)
        return q

    def joint_values(self, q: np.ndarray) -> dict[str, float]:
        q = self.check(q)
        return {name: float(v) for name, v in zip(self.joint_names, q, strict=True)}

    def within_limits(self, q: np.ndarray, tolerance: float = 0.0) -> bool:
        q = self.check(q)
        return bool(np.all(q >= self.lower - tolerance) and np.all(q <= self.upper + tolerance))

    def wrap(self, q: np.ndarray) -> np.ndarray:
        """``q`` with every revolute joint outside its limits moved by a multiple of 2 pi into
        them where that is possible (the same pose); other values are left as they are."""
        return wrap_into_limits(self.check(q), self.lower, self.upper, self.revolute)

    def random_configuration(self, rng: np.random.Generator) -> np.ndarray:
        """A configuration drawn uniformly within the limits."""
        return rng.uniform(self.lower, self.upper)


def wrap_into_limits(
    q: np.ndarray, lower: np.ndarray, upper: np.ndarray, revolute: np.ndarray
) -> np.ndarray:
    """Revolute joints outside [lower, upper] moved by k * 2 pi into it where possible."""
    q = np.array(q, dtype=np.float64)
    outside = revolute & ((q < lower) | (q > upper))
    if outside.any():
        wrapped = lower[outside] + np.mod(q[outside] - lower[outside], 2.0 * math.pi)
        fits = wrapped <= upper[outside]
        idx = np.flatnonzero(outside)[fits]
        q[idx] = wrapped[fits]
    return q


def load_robot(urdf: str | Path) -> RobotModel:
    """Load a URDF (see the module docstring for how continuous joints are bounded).

    Raises InputError for an unreadable URDF or a joint that is neither revolute, continuous
    nor prismatic (floating and planar joints have no single-number configuration).
    """
    urdf = Path(urdf)
    xml, continuous = bounded_urdf(urdf)
    try:
        model = pin.buildModelFromXML(xml)
    except (RuntimeError, ValueError) as exc:
        raise InputError(urdf, f"Pinocchio cannot build a model from it ({exc})") from None
    revolute = []
    for jid in range(1, model.njoints):
        kind = model.joints[jid].shortname()
        if kind not in _REVOLUTE_JOINTS + _PRISMATIC_JOINTS:
            raise InputError(urdf, f"joint {model.names[jid]!r} of type {kind} is not supported")
        revolute.append(kind in _REVOLUTE_JOINTS)
    links = tuple(f.name for f in model.frames if f.type == pin.FrameType.BODY)
    tree = tuple(
        (
            j.get("name", ""),
            j.get("type", ""),
            j.find("parent").get("link", ""),
            j.find("child").get("link", ""),
        )
        for j in ET.fromstring(xml).iter("joint")
        if j.find("parent") is not None and j.find("child") is not None
    )
    return RobotModel(
        urdf_path=urdf,
        urdf_xml=xml,
        model=model,
        joint_names=tuple(model.names[j] for j in range(1, model.njoints)),
        lower=model.lowerPositionLimit.copy(),
        upper=model.upperPositionLimit.copy(),
        revolute=np.array(revolute, dtype=bool),
        continuous=continuous,
        link_names=links,
        link_tree=tree,
    )


@functools.lru_cache(maxsize=1)
def load_fetch() -> RobotModel:
    """The shipped Fetch model (cached: one shared, read-only instance)."""
    return load_robot(FETCH_URDF)


def fetch_tuck(robot: RobotModel, q: np.ndarray | None = None) -> np.ndarray:
    """``q`` (default neutral) with the arm in Fetch's tuck pose; torso, head and fingers kept."""
    return robot.configuration(FETCH_TUCK_ARM, base=q)


@dataclass(frozen=True, eq=False)
class Chain:
    """A serial chain of a robot between two frames, as a Pinocchio model of its own: the
    chain's joints only, every other joint locked at ``reference`` (so the IK iterates over a
    small model).

    ``T_root_base`` places the chain's base frame in the robot's root frame (constant: the base
    must not move with the chain's joints). ``reach_m`` bounds how far the tip's origin can be
    from ``reach_center_base`` (the first joint's origin), prismatic travel included.
    """

    robot: RobotModel
    base_frame: str
    tip_frame: str
    joint_names: tuple[str, ...]
    indices: np.ndarray  # (m,) positions of the chain's joints in the robot's configuration
    model: pin.Model  # the reduced model, root = the robot's root frame
    tip_frame_id: int  # in ``model``
    lower: np.ndarray
    upper: np.ndarray
    revolute: np.ndarray
    reference: np.ndarray  # (n,) robot configuration the other joints are locked at
    T_root_base: np.ndarray  # noqa: N815
    reach_center_base: np.ndarray
    reach_m: float

    @property
    def n(self) -> int:
        return len(self.joint_names)

    def to_robot(self, q_chain: np.ndarray, q_robot: np.ndarray | None = None) -> np.ndarray:
        """The robot configuration ``q_robot`` (default: the reference) with the chain's joints
        set to ``q_chain``."""
        q = self.reference.copy() if q_robot is None else self.robot.check(q_robot).copy()
        q[self.indices] = q_chain
        return q

    def from_robot(self, q_robot: np.ndarray) -> np.ndarray:
        return self.robot.check(q_robot)[self.indices].copy()

    def random_configuration(self, rng: np.random.Generator) -> np.ndarray:
        return rng.uniform(self.lower, self.upper)

    def T_base_tip(self, q_chain: np.ndarray) -> np.ndarray:  # noqa: N802
        """Forward kinematics of the tip in the chain's base frame (allocates its own data)."""
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, np.asarray(q_chain, dtype=np.float64))
        T_root_tip = data.oMf[self.tip_frame_id].homogeneous
        return inv_T(self.T_root_base) @ T_root_tip


def make_chain(
    robot: RobotModel,
    base_frame: str,
    tip_frame: str,
    reference: np.ndarray | None = None,
) -> Chain:
    """The chain of joints from ``base_frame`` to ``tip_frame`` (the joints that move the tip
    but not the base), the others locked at ``reference`` (default neutral)."""
    model = robot.model
    base_joint = model.frames[robot.frame_id(base_frame)].parentJoint
    tip_joint = model.frames[robot.frame_id(tip_frame)].parentJoint
    base_support = set(model.supports[base_joint])
    chain_ids = [j for j in model.supports[tip_joint] if j not in base_support]
    if not chain_ids:
        raise ConfigError(f"no joint moves {tip_frame!r} relative to {base_frame!r}")
    if base_joint not in model.supports[tip_joint]:
        raise ConfigError(f"{base_frame!r} is not on the path from the root to {tip_frame!r}")
    reference = robot.neutral() if reference is None else robot.check(reference).copy()
    lock = [j for j in range(1, model.njoints) if j not in chain_ids]
    reduced = pin.buildReducedModel(model, lock, reference) if lock else pin.Model(model)
    names = tuple(model.names[j] for j in chain_ids)
    assert tuple(reduced.names[j] for j in range(1, reduced.njoints)) == names
    indices = np.array([robot.joint_index(n) for n in names])

    data = reduced.createData()
    pin.framesForwardKinematics(reduced, data, reference[indices])
    T_root_base = data.oMf[reduced.getFrameId(base_frame)].homogeneous.copy()
    lower, upper = robot.lower[indices].copy(), robot.upper[indices].copy()
    revolute = robot.revolute[indices].copy()
    # Reach: from the first joint's origin (before its own motion), the lengths of the joint
    # placements and of the tip's offset, plus the largest extension of every prismatic joint.
    tip_id = reduced.getFrameId(tip_frame)
    placements = [reduced.jointPlacements[j].translation for j in range(2, reduced.njoints)]
    placements.append(reduced.frames[tip_id].placement.translation)
    reach = sum(float(np.linalg.norm(t)) for t in placements)
    reach += float(np.sum(np.maximum(np.abs(lower), np.abs(upper))[~revolute]))
    first = reduced.parents[1]
    center_root = (data.oMi[first] * reduced.jointPlacements[1]).translation
    center_base = (inv_T(T_root_base) @ np.append(center_root, 1.0))[:3]
    return Chain(
        robot=robot,
        base_frame=base_frame,
        tip_frame=tip_frame,
        joint_names=names,
        indices=indices,
        model=reduced,
        tip_frame_id=reduced.getFrameId(tip_frame),
        lower=lower,
        upper=upper,
        revolute=revolute,
        reference=reference,
        T_root_base=T_root_base,
        reach_center_base=center_base,
        reach_m=reach,
    )


def fetch_arm_chain(robot: RobotModel | None = None, reference: np.ndarray | None = None) -> Chain:
    """The Fetch's torso + 7 arm joints from ``base_link`` to ``gripper_link`` (head and
    fingers locked at ``reference``, default neutral)."""
    robot = load_fetch() if robot is None else robot
    chain = make_chain(robot, FETCH_BASE_FRAME, FETCH_GRIPPER_FRAME, reference)
    assert chain.joint_names == FETCH_ARM_JOINTS, chain.joint_names
    return chain
