"""The push primitive (method.md, "Pushing"): the direction by an artificial potential, the
executed angle sampled around it, and the Fetch arm's motion for it, planned with inverse
kinematics and collision checks. No pybullet: every input is a plain array in the robot's base
frame (``base_link``), so the closed loop can feed it from the maps (segment centroids, model
point clouds, the support plane) as the simulator feeds it from its ground truth.

Direction. At the target t (on the support plane), every other segment centroid c_i repels
with the potential U_i = 1/r_i (r_i = |t - c_i| in the plane), and so does the closest point b
of the support rectangle's boundary, with weight w_b (``PushConfig.boundary_weight``). The
push direction is the negative gradient of their sum at t::

    F = sum_i (t - c_i) / r_i^3 + w_b (t - b) / |t - b|^3

and alpha_p is its angle in the support frame (from its x axis towards y). The executed angle
is alpha ~ N(alpha_p, sigma_p^2), sigma_p = ``PushConfig.sigma_rad`` (the paper's 0.4 rad),
drawn from the caller's seeded numpy Generator (:func:`sample_push_angle`); when the motion
for an angle is refused (a touching neighbour where the hand would go, out of reach) another
is drawn from the same distribution, up to ``PushConfig.angle_attempts`` draws.

Motion (:class:`PushPlanner`). The hand points down (gripper_link's x axis, the approach
direction, along the support's downward normal), or tilted from it by up to ``max_tilt_rad``
with the wrist leaning back along the push or towards the robot; the closed fingers' tool
point (``tool_offset_m`` along x) leads. The orientation candidates are tried in that order,
each with the palm's narrow face (7 cm) leading first, then its wide face (13 cm); the first
whose whole motion passes is taken:

1. the pre-push pose: the tool point ``height_m`` above the plane, behind the target (opposite
   the push direction) so that the hand's shape clears the target's by ``contact_gap_m``
   (both measured along the direction: the hand's collision shapes below the target's top,
   the target's box corners or cloud points); a ``start`` push puts the tool point there;
2. above it: the hand's lowest point ``approach_clearance_m`` above the tallest obstacle;
3. the push line: a straight Cartesian line along the direction, the target's distance plus
   the gap, optionally turning about the target by a small angle (the hand's position and yaw
   rotate about the support normal through the moving target);
4. the retract straight up to the approach height, and the joint move back to the rest pose.

The rest pose -> above-target and the back moves are joint-space straight lines (checked at
``transit_resolution_rad``); when one collides it goes through a via pose ``via_height_m``
higher. Cartesian paths are IK waypoints every ``line_step_m`` (3x that on the vertical
moves), each seeded from the previous one (a jump above ``max_joint_step_rad`` drops the
candidate). Every configuration is checked for self-collision and against the support's slab,
the environment (:meth:`PushPlanner.set_environment`: a room's walls and furniture) and the
obstacles with a ``collision_margin_m`` clearance: all obstacles on the way down;
during the line and the retract the target is left out for the hand's links (which touch
it), not for the rest of the arm; on the way back the target is checked where the push
leaves it (translated by the push).

A push whose target would end within ``workspace_margin_m`` of the support boundary (its
footprint radius included) is shortened to end there; one shortened below ``min_distance_m``,
or with no candidate whose motion is reachable and collision-free, is refused
(``PushPlan.ok`` False, ``reason`` and ``detail`` say why; no trajectory), so nothing moves.

The trajectories (:mod:`gtsam_ip.robot.trajectory`) are timed within the URDF's velocity
limits (scaled by ``MotionConfig.velocity_scale``) and ``MotionConfig``'s acceleration limits;
the push line at ``speed_mps``, the vertical moves at ``MotionConfig.vertical_speed``.
Cheap tests refuse, in a few multiplications instead of IK solves, what could not pass (in
clutter most candidates are refused): before each waypoint's IK, the waypoint within the
arm's reach (:class:`ArmReach`: the wrist-flex joint within the upper arm and forearm's
length of where the shoulder pan can put the shoulder; ``PushConfig.reach_prefilter``; the
IK would fail there, so the refusal's stage and reason are the same), and before the
pre-push pose's IK no point of an obstacle cloud within ``collision_margin_m`` of the hand's
shapes there (``hand_prefilter``; the gripper's pose alone places the hand). A pre-push pose
whose full check finds only the hand's links touching obstacles is not solved again from
other seeds. Both tests are necessary conditions, so they refuse nothing the IK and the
checks would accept; skipping solves does shift the solver's later restarts (below), so an
episode may still take another path.

Planning is deterministic: each plan solves with the planner's IK solver brought back to its
initial state (seeded restarts, :meth:`~gtsam_ip.robot.ik.IKSolver.reset`), so its result
depends only on its inputs (IK time budgets aside: a solve that runs out of time fails). The
obstacle clouds' octrees are kept between plans (a decision plans many candidates against the
same clouds).
"""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin
from scipy.spatial import cKDTree

from gtsam_ip.errors import ConfigError
from gtsam_ip.robot.collision import CollisionChecker
from gtsam_ip.robot.config import DEFAULT_ROBOT_CONFIG, RobotConfig
from gtsam_ip.robot.ik import IKSolver, make_ik
from gtsam_ip.robot.model import (
    FETCH_GRIPPER_FRAME,
    FETCH_GRIPPER_JOINTS,
    RobotModel,
    load_fetch,
    make_chain,
)
from gtsam_ip.robot.trajectory import JointTrajectory, time_parameterise

#: Refusal reasons (``PushPlan.reason``).
WORKSPACE = "workspace"
UNREACHABLE = "unreachable"
COLLISION = "collision"

#: Links whose shapes make the hand (their shape relative to gripper_link never changes: the
#: wrist flex cylinder turns about its own axis with the wrist roll).
HAND_LINKS = (
    "wrist_flex_link",
    "wrist_roll_link",
    "gripper_link",
    "l_gripper_finger_link",
    "r_gripper_finger_link",
)
#: The chain the planner moves: the 7 arm joints; the torso stays (the head camera rides on it).
PUSH_CHAIN_BASE = "torso_lift_link"

#: The arm's way out of (and back into) the tuck pose: the tuck with the upper arm raised and
#: rolled, the hand half a metre above the table's height in front of the robot. The tuck is
#: folded 4 cm from the torso, and a joint-space line from it to a pose above the table
#: sweeps the forearm through the torso; from this pose it does not. Found by a search over
#: modified tuck poses: its moves to and from the tuck, and to 67 random poses above a table
#: 0.5 m in front, kept 3 cm from the table and 2 cm from the robot's other links.
FETCH_UNTUCK_ARM = {
    "shoulder_pan_joint": 1.32,
    "shoulder_lift_joint": -0.2,
    "upperarm_roll_joint": -1.8,
    "elbow_flex_joint": 1.72,
    "forearm_roll_joint": 0.0,
    "wrist_flex_joint": 1.0,
    "wrist_roll_joint": 0.0,
}

_TABLE = "__support__"
#: Octrees (and k-d trees) of obstacle clouds the planner keeps between plans (a memory
#: bound, not a behaviour: a cloud whose tree was dropped gets the same one again).
_OCTREES_KEPT = 64
_MOVED = "__target_after_push__"


# ------------------------------------------------------------------------------ geometry


@dataclass(frozen=True)
class SupportRect:
    """The support plane's rectangle (the table top) in the base frame: ``T_base_top`` puts the
    origin at the top face's centre with z its upward normal and x, y along its sides of
    ``size`` (m). ``thickness`` is the slab below the top that collision checks use."""

    T_base_top: np.ndarray
    size: tuple[float, float]
    thickness: float = 0.05

    def __post_init__(self) -> None:
        T = np.asarray(self.T_base_top, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ConfigError(f"SupportRect.T_base_top must be a finite 4x4 pose, got {T!r}")
        if len(self.size) != 2 or min(self.size) <= 0 or self.thickness <= 0:
            raise ConfigError(
                f"SupportRect: size {self.size} and thickness {self.thickness} must be positive"
            )
        object.__setattr__(self, "T_base_top", T)

    @property
    def normal(self) -> np.ndarray:
        return self.T_base_top[:3, 2].copy()

    @property
    def origin(self) -> np.ndarray:
        return self.T_base_top[:3, 3].copy()

    def to_plane(self, points: np.ndarray) -> np.ndarray:
        """(N, 2) coordinates along the rectangle's sides of base-frame points (N, 3)."""
        p = np.atleast_2d(np.asarray(points, dtype=np.float64)) - self.T_base_top[:3, 3]
        return p @ self.T_base_top[:3, :2]

    def heights(self, points: np.ndarray) -> np.ndarray:
        """Heights of base-frame points above the plane."""
        p = np.atleast_2d(np.asarray(points, dtype=np.float64)) - self.T_base_top[:3, 3]
        return p @ self.T_base_top[:3, 2]

    def from_plane(self, xy: np.ndarray, height: float = 0.0) -> np.ndarray:
        """Base-frame point of plane coordinates ``xy`` at ``height`` above the plane."""
        xy = np.asarray(xy, dtype=np.float64)
        R, t = self.T_base_top[:3, :3], self.T_base_top[:3, 3]
        return t + R[:, 0] * xy[0] + R[:, 1] * xy[1] + R[:, 2] * height

    def direction(self, angle: float) -> np.ndarray:
        """Base-frame unit vector in the plane at ``angle`` (from the x side towards y)."""
        R = self.T_base_top[:3, :3]
        return R[:, 0] * math.cos(angle) + R[:, 1] * math.sin(angle)

    def angle_of(self, direction: np.ndarray) -> float:
        d = self.T_base_top[:3, :2].T @ np.asarray(direction, dtype=np.float64)
        return math.atan2(d[1], d[0])

    def closest_boundary_point(self, xy: np.ndarray) -> np.ndarray:
        """The closest point of the rectangle's boundary to plane point ``xy``."""
        hx, hy = self.size[0] / 2, self.size[1] / 2
        x, y = float(xy[0]), float(xy[1])
        if abs(x) > hx or abs(y) > hy:
            return np.array([min(max(x, -hx), hx), min(max(y, -hy), hy)])
        gaps = (hx - x, x + hx, hy - y, y + hy)
        k = int(np.argmin(gaps))
        return np.array([(hx, y), (-hx, y), (x, hy), (x, -hy)][k], dtype=np.float64)

    def exit_distance(self, xy: np.ndarray, direction_xy: np.ndarray, margin: float) -> float:
        """How far plane point ``xy`` can move along ``direction_xy`` (unit) before it comes
        within ``margin`` of the boundary (moving outwards; a point already that close may
        move inwards). 0 when it cannot move at all, -inf when the rectangle is smaller than
        the margins."""
        point = np.asarray(xy, dtype=np.float64).reshape(1, 2)
        return self.min_exit_distance(point, direction_xy, margin)

    def min_exit_distance(self, xy: np.ndarray, direction_xy: np.ndarray, margin: float) -> float:
        """The least :meth:`exit_distance` of the plane points ``xy`` (N, 2), N >= 1, all
        at once: along each axis the point nearest the side ahead decides (the same value,
        bit for bit, as the least of the points' own: each axis' distance falls as the
        point nears the side)."""
        hx, hy = self.size[0] / 2 - margin, self.size[1] / 2 - margin
        if hx <= 0 or hy <= 0:
            return -math.inf
        xy = np.asarray(xy, dtype=np.float64)
        out = math.inf
        for axis, half in ((0, hx), (1, hy)):
            d = direction_xy[axis]
            if d > 1e-12:
                out = min(out, (half - float(xy[:, axis].max())) / d)
            elif d < -1e-12:
                out = min(out, (-half - float(xy[:, axis].min())) / d)
        return max(out, 0.0)


@dataclass(frozen=True)
class Obstacle:
    """Something the hand must keep clear of, in the base frame: a box (``T_base_box`` at its
    centre, ``size``) or a point cloud (``points``). ``points`` holds the box's corners or the
    cloud: the planner measures extents on them."""

    name: str
    points: np.ndarray
    T_base_box: np.ndarray | None = None
    size: np.ndarray | None = None

    @classmethod
    def box(cls, name: str, T_base_box: np.ndarray, size) -> Obstacle:  # noqa: N803
        T = np.asarray(T_base_box, dtype=np.float64)
        size = np.asarray(size, dtype=np.float64)
        if T.shape != (4, 4) or size.shape != (3,) or not np.all(size > 0):
            raise ConfigError(f"obstacle {name!r}: a box needs a 4x4 pose and 3 positive sizes")
        signs = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)])
        corners = (signs * size / 2) @ T[:3, :3].T + T[:3, 3]
        return cls(name, corners, T, size)

    @classmethod
    def cloud(cls, name: str, points_base: np.ndarray) -> Obstacle:
        points = np.asarray(points_base, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
            raise ConfigError(f"obstacle {name!r}: points must be a non-empty (N, 3) array")
        if not np.all(np.isfinite(points)):
            raise ConfigError(f"obstacle {name!r}: points must be finite")
        return cls(name, points)

    @property
    def is_box(self) -> bool:
        return self.T_base_box is not None

    @property
    def centroid(self) -> np.ndarray:
        return self.T_base_box[:3, 3].copy() if self.is_box else self.points.mean(axis=0)

    def translated(self, offset: np.ndarray, name: str | None = None) -> Obstacle:
        offset = np.asarray(offset, dtype=np.float64)
        T = None
        if self.T_base_box is not None:
            T = self.T_base_box.copy()
            T[:3, 3] += offset
        return Obstacle(name or self.name, self.points + offset, T, self.size)


def _cloud_key(points: np.ndarray) -> tuple:
    """What names a cloud's contents (its shape and a hash of its bytes)."""
    points = np.ascontiguousarray(points, dtype=np.float64)
    return points.shape, hashlib.blake2b(points.tobytes(), digest_size=16).digest()


def _kept(cache: dict, key, make):
    """``cache[key]``, made by ``make()`` when missing; a cache holding more than
    :data:`_OCTREES_KEPT` entries is emptied first (a memory bound: an entry made again is
    the same)."""
    value = cache.get(key)
    if value is None:
        if len(cache) > _OCTREES_KEPT:
            cache.clear()
        value = cache[key] = make()
    return value


class _CloudKeys:
    """:func:`_cloud_key` of the clouds the planner was given, remembered by the array
    object (held, so that its id is not reused) for the next plans of a decision, whose
    obstacles are the same arrays: a cloud is hashed once, not once per candidate.
    Obstacle points are not expected to change in place."""

    def __init__(self, kept: int):
        self.kept = kept
        self._keys: dict[int, tuple[np.ndarray, tuple]] = {}

    def __call__(self, points: np.ndarray) -> tuple:
        entry = self._keys.get(id(points))
        if entry is not None and entry[0] is points:
            return entry[1]
        if len(self._keys) > self.kept:
            self._keys.clear()
        key = _cloud_key(points)
        self._keys[id(points)] = (points, key)
        return key


def potential_direction(
    target: np.ndarray,
    others: np.ndarray,
    support: SupportRect,
    boundary_weight: float = 1.0,
) -> tuple[float, np.ndarray]:
    """``(alpha_p, F)``: the push angle (support frame) and the 2-D repulsion at ``target``
    from the ``others`` (K, 3) centroids and the support's closest boundary point (module
    docstring). Distances below 1 mm count as 1 mm; a zero force gives angle 0."""
    t = support.to_plane(target)[0]
    force = np.zeros(2)
    others = np.asarray(others, dtype=np.float64).reshape(-1, 3)
    if len(others):
        r = t - support.to_plane(others)
        dist = np.maximum(np.linalg.norm(r, axis=1), 1e-3)
        force += (r / dist[:, None] ** 3).sum(axis=0)
    if boundary_weight > 0:
        r = t - support.closest_boundary_point(t)
        dist = max(float(np.linalg.norm(r)), 1e-3)
        force += boundary_weight * r / dist**3
    if not np.linalg.norm(force) > 1e-12:
        return 0.0, force
    return math.atan2(force[1], force[0]), force


def sample_push_angle(alpha_p: float, sigma: float, rng: np.random.Generator) -> float:
    """The executed angle: alpha ~ N(alpha_p, sigma^2) (one draw from ``rng``)."""
    return float(alpha_p + sigma * rng.standard_normal())


def _inside_box(points: np.ndarray, box: Obstacle) -> bool:
    """Whether any of ``points`` (N, 3) lies inside the box obstacle."""
    T = box.T_base_box
    local = (points - T[:3, 3]) @ T[:3, :3]
    return bool(np.any(np.all(np.abs(local) < box.size / 2, axis=1)))


def _touched_by_hand(name: str) -> tuple[tuple[str, str], ...]:
    """The (link, obstacle) pairs a push or grasp leaves unchecked: the hand's links against
    the object it touches."""
    return tuple((link, name) for link in HAND_LINKS)


def _rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    return pin.exp3(np.asarray(axis, dtype=np.float64) * angle)


# -------------------------------------------------------------------------------- result


@dataclass(frozen=True)
class PushPlan:
    """A planned (``ok``) or refused push. Angles in the support frame, points in the base
    frame (the tool point). ``distance_m`` is what the target should move (a ``start`` push:
    what the hand travels), after shortening; ``trajectories`` are the timed full-robot
    motions, labelled ``approach``, ``descend``, ``push``, ``retract`` and ``return`` (an
    approach or return through a via pose has two legs with the same label); empty when
    refused."""

    ok: bool
    reason: str
    detail: str
    angle_rad: float
    direction: np.ndarray
    potential_angle_rad: float | None
    requested_distance_m: float
    distance_m: float
    shortened: bool
    speed_mps: float
    line_start: np.ndarray | None = None
    line_end: np.ndarray | None = None
    candidate: str = ""
    trajectories: tuple[JointTrajectory, ...] = ()
    planning_time_s: float = 0.0
    ik_solves: int = 0
    collision_checks: int = 0

    def trajectory(self, label: str) -> list[JointTrajectory]:
        return [t for t in self.trajectories if t.label == label]

    @property
    def duration_s(self) -> float:
        return float(sum(t.duration for t in self.trajectories))

    @property
    def final_configuration(self) -> np.ndarray | None:
        return self.trajectories[-1].end.copy() if self.trajectories else None

    def summary(self) -> dict:
        """A JSON-friendly description (for logs and ground truth)."""
        return {
            "ok": self.ok,
            "reason": self.reason,
            "detail": self.detail,
            "angle_deg": math.degrees(self.angle_rad),
            "potential_angle_deg": None
            if self.potential_angle_rad is None
            else math.degrees(self.potential_angle_rad),
            "requested_distance_m": self.requested_distance_m,
            "distance_m": self.distance_m,
            "shortened": self.shortened,
            "candidate": self.candidate,
            "duration_s": self.duration_s,
            "planning_time_s": self.planning_time_s,
        }


@dataclass(frozen=True)
class GraspPlan:
    """A planned (``ok``) or refused grasp: the timed full-robot motions ``approach`` (out
    of the rest pose to the pre-grasp pose, fingers open), ``reach`` (the straight line in
    along the approach axis) and ``lift`` (straight up); the caller closes the fingers
    between reach and lift."""

    ok: bool
    reason: str
    detail: str
    opening_m: float
    trajectories: tuple[JointTrajectory, ...] = ()
    planning_time_s: float = 0.0

    def trajectory(self, label: str) -> list[JointTrajectory]:
        return [t for t in self.trajectories if t.label == label]


class _Refused(Exception):
    """A candidate refused at ``stage``; ``hand_only``: a collision of the hand's links with
    obstacles only, which the gripper's pose alone decides (another IK solution of the same
    pose meets it too)."""

    def __init__(self, stage: int, reason: str, detail: str, hand_only: bool = False):
        super().__init__(detail)
        self.stage, self.reason, self.detail = stage, reason, detail
        self.hand_only = hand_only


@dataclass
class _Counters:
    ik: int = 0
    checks: int = 0
    reach: int = 0  # reach tests (ArmReach) made before the IK
    hand_tests: int = 0  # clouds tested against the hand's shapes before the IK


@dataclass(frozen=True)
class _Candidate:
    label: str
    R_base_gripper: np.ndarray  # noqa: N815


@dataclass(frozen=True)
class ArmReach:
    """A necessary condition for the Fetch's arm to reach a gripper pose, in a few
    multiplications (no IK): the wrist-flex joint's centre, which sits a fixed offset back
    along the gripper's x axis (the wrist roll turns about that axis), must lie within the
    upper arm's and forearm's length (``arm_m``, the joint placements from the upper-arm roll
    to the wrist flex: no configuration puts them farther apart) of the shoulder-lift joint's
    centre, which the shoulder pan carries on a circle about its axis within its limits.
    Every number comes from the robot model (:meth:`from_robot`); the test ignores the other
    joints' limits and collisions, so a pose it passes may still be unreachable, but one it
    fails is (up to ``margin``)."""

    pan_origin: np.ndarray  # the shoulder-pan joint's origin, base frame
    pan_frame: np.ndarray  # its frame's rotation at pan angle 0 (z: the pan axis), base frame
    lift_offset: np.ndarray  # the shoulder-lift joint's origin in the pan frame at angle 0
    pan_limits: tuple[float, float]
    arm_m: float
    wrist_in_gripper: np.ndarray  # the wrist-flex joint's origin in the gripper frame

    @classmethod
    def from_robot(cls, robot: RobotModel, q: np.ndarray) -> ArmReach:
        """From the Fetch model at ``q`` (its torso height)."""
        model = robot.model
        ids = {n: model.getJointId(n) for n in _REACH_JOINTS}
        pan, lift, wrist = (ids[n] for n in _REACH_JOINTS)
        q0 = np.asarray(q, dtype=np.float64).copy()
        q0[robot.joint_index("shoulder_pan_joint")] = 0.0
        data = model.createData()
        pin.framesForwardKinematics(model, data, q0)
        M_pan = data.oMi[pan]
        arm = sum(
            float(np.linalg.norm(model.jointPlacements[j].translation))
            for j in range(lift + 1, wrist + 1)
        )
        T_gripper = data.oMf[model.getFrameId(FETCH_GRIPPER_FRAME)]
        wrist_in_gripper = (T_gripper.inverse() * data.oMi[wrist]).translation.copy()
        k = robot.joint_index("shoulder_pan_joint")
        return cls(
            pan_origin=M_pan.translation.copy(),
            pan_frame=M_pan.rotation.copy(),
            lift_offset=(M_pan.inverse() * data.oMi[lift]).translation.copy(),
            pan_limits=(float(robot.lower[k]), float(robot.upper[k])),
            arm_m=arm,
            wrist_in_gripper=wrist_in_gripper,
        )

    def slack(self, p_gripper: np.ndarray, R_gripper: np.ndarray) -> float:  # noqa: N803
        """How much nearer (m) than the arm's length the wrist-flex joint of a gripper at
        ``p_gripper``, ``R_gripper`` (base frame) would be to the nearest place the shoulder
        pan can carry the shoulder-lift joint to; negative: out of reach."""
        return float(
            self.slacks(np.reshape(p_gripper, (1, 3)), np.reshape(R_gripper, (1, 3, 3)))[0]
        )

    def slacks(self, p_gripper: np.ndarray, R_gripper: np.ndarray) -> np.ndarray:  # noqa: N803
        """:meth:`slack` of (K, 3) gripper positions with their (K, 3, 3) rotations."""
        w = (p_gripper + R_gripper @ self.wrist_in_gripper - self.pan_origin) @ self.pan_frame
        off = self.lift_offset
        radius = math.hypot(off[0], off[1])
        phi = np.arctan2(w[:, 1], w[:, 0]) - math.atan2(off[1], off[0])
        theta = np.clip(phi, self.pan_limits[0], self.pan_limits[1])
        rho = np.hypot(w[:, 0], w[:, 1])
        horizontal2 = rho * rho + radius * radius - 2.0 * rho * radius * np.cos(phi - theta)
        dz = w[:, 2] - off[2]
        return self.arm_m - np.sqrt(np.maximum(horizontal2, 0.0) + dz * dz)


#: Joints of :class:`ArmReach`: the shoulder pan, the shoulder lift and the wrist flex.
_REACH_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "wrist_flex_joint")


@dataclass(frozen=True)
class _Solid:
    """One of the hand's collision shapes in the gripper frame: a box (``radius`` 0,
    ``half`` its half sides) or a cylinder along its z (``radius``, ``half`` = (0, 0, half
    length)), placed at ``R``, ``t``."""

    R: np.ndarray
    t: np.ndarray
    half: np.ndarray
    radius: float

    def distances(self, points: np.ndarray) -> np.ndarray:
        """Each point's distance (gripper frame) to the solid, 0 inside."""
        local = (points - self.t) @ self.R
        if self.radius == 0.0:
            out = np.maximum(np.abs(local) - self.half, 0.0)
            return np.sqrt((out * out).sum(axis=1))
        radial = np.maximum(np.hypot(local[:, 0], local[:, 1]) - self.radius, 0.0)
        axial = np.maximum(np.abs(local[:, 2]) - self.half[2], 0.0)
        return np.hypot(radial, axial)

    @property
    def bound(self) -> float:
        """The radius about the solid's centre ``t`` that holds it."""
        return float(np.linalg.norm(self.half) + self.radius)

    @property
    def inner(self) -> float:
        """The radius about the solid's centre ``t`` that it holds."""
        if self.radius == 0.0:
            return float(np.min(self.half))
        return float(min(self.radius, self.half[2]))


@dataclass
class _Path:
    """Robot configurations along a Cartesian path and the tool's distance at each."""

    q: list[np.ndarray] = field(default_factory=list)
    s: list[float] = field(default_factory=list)


# ------------------------------------------------------------------------------- planner


class PushPlanner:
    """Plans pushes for the Fetch's arm (module docstring). ``q_rest`` is the full robot
    configuration the arm starts from and returns to (the tuck), which also fixes the torso,
    head and fingers; the planner moves the 7 arm joints."""

    def __init__(
        self,
        q_rest: np.ndarray,
        robot: RobotModel | None = None,
        config: RobotConfig = DEFAULT_ROBOT_CONFIG,
    ):
        self.robot = load_fetch() if robot is None else robot
        self.config = config
        self.q_rest = self.robot.check(q_rest).copy()
        self.chain = make_chain(self.robot, PUSH_CHAIN_BASE, FETCH_GRIPPER_FRAME, self.q_rest)
        self._T_base_chain = self.chain.T_root_base.copy()
        self._T_chain_base = np.linalg.inv(self._T_base_chain)
        collision = replace(config.collision, obstacle_margin_m=config.push.collision_margin_m)
        self.checker = CollisionChecker(self.robot, collision)
        motion = config.motion
        self._v_limits = self.robot.model.velocityLimit.copy() * motion.velocity_scale
        self._a_limits = np.where(
            self.robot.revolute, motion.revolute_acceleration, motion.prismatic_acceleration
        )
        cont = set(self.robot.continuous)
        self._continuous = np.array([n in cont for n in self.robot.joint_names])
        shoulder = self.chain.reach_center_base
        self._shoulder_base = self._T_base_chain[:3, :3] @ shoulder + self._T_base_chain[:3, 3]
        self._tool_in_gripper = np.array([config.push.tool_offset_m, 0.0, 0.0])
        self._ik_config = replace(config.ik, time_budget_s=config.push.ik_time_budget_s)
        self._hand_points, self._hand_solids = self._hand_shapes()
        self.reach = ArmReach.from_robot(self.robot, self.q_rest)
        self._octrees: dict = {}  # the last plans' clouds' octrees (_load_obstacles)
        self._kdtrees: dict = {}  # ... and k-d trees (_hand_clear)
        self._cloud_key = _CloudKeys(_OCTREES_KEPT)
        self._ik: IKSolver | None = None  # made at the first plan (_fresh_ik)
        self._environment: tuple[Obstacle, ...] = ()

    # ------------------------------------------------------------------ public entry points

    @property
    def reach_centre_base(self) -> np.ndarray:
        """The arm's first joint (the centre of its reach) in the base frame."""
        return self._shoulder_base.copy()

    @property
    def environment(self) -> tuple[Obstacle, ...]:
        return self._environment

    def set_environment(self, obstacles: Sequence[Obstacle]) -> None:
        """Static obstacles checked in every plan from now on (a room's walls and furniture,
        in the base frame): never left out the way a push's target is, and not counted in
        the approach height or the potential field (which are about the objects on the
        support). Names must be unique and differ from the objects'."""
        obstacles = tuple(obstacles)
        names = [o.name for o in obstacles]
        if len(set(names)) != len(names) or {_TABLE, _MOVED} & set(names):
            raise ConfigError(f"environment names must be unique and not reserved: {names}")
        self._environment = obstacles

    def plan_potential(
        self,
        target: np.ndarray,
        others: np.ndarray,
        support: SupportRect,
        rng: np.random.Generator,
        obstacles: tuple[Obstacle, ...] | list[Obstacle] = (),
        target_name: str | None = None,
        **kwargs,
    ) -> PushPlan:
        """A push of ``target`` (its centroid) in the potential field's direction, the angle
        sampled with ``rng``; a refused angle is drawn again, up to
        ``PushConfig.angle_attempts`` draws in all (the last refusal is returned, its
        ``planning_time_s`` the total). ``kwargs`` go to :meth:`plan`."""
        t0 = time.perf_counter()
        cfg = self.config.push
        alpha_p, _ = potential_direction(target, others, support, cfg.boundary_weight)
        plan = None
        for _ in range(cfg.angle_attempts):
            alpha = sample_push_angle(alpha_p, cfg.sigma_rad, rng)
            plan = self.plan(
                alpha,
                support,
                obstacles,
                target=target,
                target_name=target_name,
                potential_angle=alpha_p,
                **kwargs,
            )
            if plan.ok:
                break
        assert plan is not None
        return replace(plan, planning_time_s=time.perf_counter() - t0)

    def plan(
        self,
        angle: float,
        support: SupportRect,
        obstacles: tuple[Obstacle, ...] | list[Obstacle] = (),
        *,
        target: np.ndarray | None = None,
        start: np.ndarray | None = None,
        target_name: str | None = None,
        distance: float | None = None,
        speed: float | None = None,
        height: float | None = None,
        rotation: float = 0.0,
        q_start: np.ndarray | None = None,
        potential_angle: float | None = None,
        may_touch: Sequence[str] = (),
    ) -> PushPlan:
        """A push at ``angle`` (support frame, rad) of ``target`` (a centroid: the hand starts
        behind it) or from ``start`` (the tool point comes down there, as the finger's pushes
        do); exactly one of the two. ``target_name`` names the target's obstacle among
        ``obstacles`` (its shape sets the stand-off and the workspace radius; the hand may
        touch it). ``distance``, ``speed``, ``height`` default to the config; ``rotation``
        (rad, target pushes only) turns the hand about the target during the line.
        ``q_start`` is where the arm is (default the rest pose). ``may_touch`` names
        obstacles the hand's links may brush during the push line and the retract, as they
        touch the target (in a cluster a push moves its neighbours too); the pre-push pose,
        the descent and the rest of the arm still keep clear of them."""
        t0 = time.perf_counter()
        cfg = self.config.push
        if (target is None) == (start is None):
            raise ConfigError("a push needs exactly one of target and start")
        if rotation and target is None:
            raise ConfigError("a rotation about the target needs a target, not a start point")
        names = [o.name for o in obstacles]
        reserved = {_TABLE, _MOVED} | {o.name for o in self._environment}
        if len(set(names)) != len(names) or reserved & set(names):
            raise ConfigError(f"obstacle names must be unique and not reserved: {names}")
        target_obstacle = None
        if target_name is not None:
            if target_name not in names:
                raise ConfigError(f"target {target_name!r} is not among the obstacles {names}")
            target_obstacle = obstacles[names.index(target_name)]
        if not set(may_touch) <= set(names):
            raise ConfigError(f"may_touch {sorted(may_touch)} are not all among {names}")
        distance = cfg.distance_m if distance is None else float(distance)
        speed = cfg.speed_mps if speed is None else float(speed)
        height = cfg.height_m if height is None else float(height)
        if not (distance > 0 and speed > 0 and height >= 0):
            raise ConfigError(
                f"push distance {distance}, speed {speed} must be positive, height {height} >= 0"
            )
        q_start = self.q_rest if q_start is None else self.robot.check(q_start)
        direction = support.direction(angle)
        d_xy = np.array([math.cos(angle), math.sin(angle)])
        base = dict(
            angle_rad=float(angle),
            direction=direction,
            potential_angle_rad=potential_angle,
            requested_distance_m=distance,
            speed_mps=speed,
        )

        # The workspace: shorten the push so that it ends inside the support's boundary.
        point = target if target is not None else start
        point = np.asarray(point, dtype=np.float64)
        xy = support.to_plane(point)[0]
        radius = 0.0
        if target_obstacle is not None:
            foot = support.to_plane(target_obstacle.points) - xy
            radius = float(np.max(np.linalg.norm(foot, axis=1)))
        limit = support.exit_distance(xy, d_xy, cfg.workspace_margin_m + radius)
        executed = min(distance, limit)
        shortened = executed < distance
        if executed < max(cfg.min_distance_m, 1e-9):
            what = "the target's footprint" if target is not None else "the push's end"
            detail = (
                f"{what} would leave the workspace (within {cfg.workspace_margin_m:.3f} m of the "
                f"support's edge): at most {max(limit, 0.0):.3f} m possible along "
                f"{math.degrees(angle):.1f} deg, below the minimum {cfg.min_distance_m:.3f} m"
            )
            return self._refusal(base, executed, shortened, WORKSPACE, detail, t0, _Counters())

        loaded = []

        def load() -> None:  # the collision checker's scene, once a candidate needs it
            if not loaded:
                self._load_obstacles(support, obstacles, target_obstacle, executed * direction)
                loaded.append(True)

        counters = _Counters()
        ik = self._fresh_ik()
        best: _Refused | None = None
        top = max([0.0] + [float(np.max(support.heights(o.points))) for o in obstacles])
        made: dict[str, list] = {}

        def clouds() -> list:  # the cloud obstacles and their k-d trees, once needed
            if "clouds" not in made:
                everything = (*self._environment, *obstacles)
                made["clouds"] = [(o, self._kdtree(o.points)) for o in everything if not o.is_box]
            return made["clouds"]

        target_extent = None  # how far the target reaches back along the push, its top
        if target_obstacle is not None:
            target_extent = (
                float(np.max((point - target_obstacle.points) @ direction)),
                float(np.max(support.heights(target_obstacle.points))),
            )
        for cand in self._candidates(direction, support.normal, point):
            try:
                trajectories, line = self._try_candidate(
                    cand,
                    ik,
                    counters,
                    support,
                    obstacles,
                    target_obstacle,
                    point,
                    target is not None,
                    direction,
                    executed,
                    speed,
                    height,
                    rotation,
                    q_start,
                    top,
                    load,
                    clouds,
                    target_extent,
                    tuple(may_touch),
                )
            except _Refused as refused:
                if best is None or refused.stage > best.stage:
                    best = refused
                continue
            return PushPlan(
                ok=True,
                reason="",
                detail="shortened to stay in the workspace" if shortened else "",
                distance_m=executed,
                shortened=shortened,
                line_start=line[0],
                line_end=line[1],
                candidate=cand.label,
                trajectories=tuple(trajectories),
                planning_time_s=time.perf_counter() - t0,
                ik_solves=counters.ik,
                collision_checks=counters.checks,
                **base,
            )
        assert best is not None
        return self._refusal(base, executed, shortened, best.reason, best.detail, t0, counters)

    def plan_grasp(
        self,
        T_base_gripper: np.ndarray,  # noqa: N803
        support: SupportRect,
        obstacles: tuple[Obstacle, ...] | list[Obstacle] = (),
        *,
        target_name: str | None = None,
        approach_m: float = 0.1,
        lift_m: float = 0.1,
        opening_m: float = 0.05,
        q_start: np.ndarray | None = None,
    ) -> GraspPlan:
        """A grasp with gripper_link at ``T_base_gripper`` (its x axis the approach, the
        fingers closing along y): out of the rest pose to ``approach_m`` back along x with
        the fingers ``opening_m`` open, straight in, then (fingers closed by the caller)
        ``lift_m`` straight up. Checked like a push; the target (``target_name``) may be
        touched on the way in and is carried on the way up."""
        t0 = time.perf_counter()
        cfg = self.config.push
        T = np.asarray(T_base_gripper, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ConfigError(f"T_base_gripper must be a finite 4x4 pose, got {T!r}")
        names = [o.name for o in obstacles]
        if target_name is not None and target_name not in names:
            raise ConfigError(f"target {target_name!r} is not among the obstacles {names}")
        q0 = self.q_rest if q_start is None else self.robot.check(q_start)
        fingers = [self.robot.joint_index(n) for n in FETCH_GRIPPER_JOINTS]
        lo, hi = self.robot.lower[fingers], self.robot.upper[fingers]
        q_open = q0.copy()
        q_open[fingers] = np.clip(opening_m, lo, hi)
        self._load_obstacles(support, obstacles, None, np.zeros(3))
        ik = self._fresh_ik()
        counters = _Counters()
        R = T[:3, :3]
        p_grasp = T[:3, 3] + R @ self._tool_in_gripper
        approach_axis = R[:, 0]
        ignore_target = () if target_name is None else _touched_by_hand(target_name)
        up = support.normal
        try:
            p_pre = p_grasp - approach_axis * approach_m
            q_pre = self._solve(ik, counters, p_pre, R, q_open, 0, "the pre-grasp pose")
            self._check(counters, q_pre, (), 0, "the pre-grasp pose")
            n_in = max(1, int(math.ceil(approach_m / cfg.line_step_m)))
            ins = [p_pre + approach_axis * (approach_m * k / n_in) for k in range(n_in + 1)]
            reach = self._cartesian(
                ik, counters, ins, [R] * len(ins), q_pre, 0.0, ignore_target, 1, "the reach"
            )
            n_up = max(1, int(math.ceil(lift_m / cfg.line_step_m)))
            ups = [p_grasp + up * (lift_m * k / n_up) for k in range(n_up + 1)]
            lift = self._cartesian(
                ik, counters, ups, [R] * len(ups), reach.q[-1], 0.0, ignore_target, 2, "the lift"
            )
            q_out = self._unwrap(self.q_untucked(q_open), q0)
            if self._transit_collides(counters, q0, q_out, ()):
                raise _Refused(3, COLLISION, "approach: the move out of the rest pose collides")
            via = p_pre + up * cfg.via_height_m
            legs = [[q0, q_out]]
            legs += self._transit(ik, counters, q_out, q_pre, via, R, (), 3, "approach", q_pre)
        except _Refused as refused:
            return GraspPlan(
                False,
                refused.reason,
                refused.detail,
                float(opening_m),
                planning_time_s=time.perf_counter() - t0,
            )
        motion = self.config.motion
        lift_closed = _Path([q.copy() for q in lift.q], list(lift.s))
        for q in lift_closed.q:
            q[fingers] = lo  # closed: the fingers press on what they hold
        trajectories = (
            self._joint_moves(legs, "approach")
            + [self._timed(reach, motion.vertical_speed, "reach")]
            + [self._timed(lift_closed, motion.vertical_speed, "lift")]
        )
        return GraspPlan(
            True, "", "", float(opening_m), tuple(trajectories), time.perf_counter() - t0
        )

    # ------------------------------------------------------------------ pieces

    def _refusal(self, base, executed, shortened, reason, detail, t0, counters) -> PushPlan:
        return PushPlan(
            ok=False,
            reason=reason,
            detail=detail,
            distance_m=float(max(executed, 0.0)),
            shortened=shortened,
            planning_time_s=time.perf_counter() - t0,
            ik_solves=counters.ik,
            collision_checks=counters.checks,
            **base,
        )

    @property
    def velocity_limits(self) -> np.ndarray:
        """Per joint of the robot: the URDF's velocity limits times the velocity scale."""
        return self._v_limits.copy()

    @property
    def acceleration_limits(self) -> np.ndarray:
        return self._a_limits.copy()

    def q_untucked(self, q: np.ndarray | None = None) -> np.ndarray:
        """``q`` (default the rest pose) with the arm in :data:`FETCH_UNTUCK_ARM`."""
        q = self.q_rest if q is None else q
        return self.robot.configuration(FETCH_UNTUCK_ARM, base=q)

    def _hand_shapes(self) -> tuple[np.ndarray, list[_Solid]]:
        """Points on the hand's collision shapes (box edges and cylinder rims and sides, every
        centimetre or so) in the gripper_link frame, the fingers as in the rest pose, and
        the shapes themselves (:class:`_Solid`). The stand-off takes the hand's extent below
        the target's top from the points, so the edges that cross that height must be
        sampled, not only the corners."""
        import coal

        model = self.robot.model
        geom = pin.buildGeomFromUrdfString(model, self.robot.urdf_xml, pin.GeometryType.COLLISION)
        data, gdata = model.createData(), pin.GeometryData(geom)
        pin.framesForwardKinematics(model, data, self.q_rest)
        pin.updateGeometryPlacements(model, data, geom, gdata, self.q_rest)
        T_gripper_base = data.oMf[model.getFrameId(FETCH_GRIPPER_FRAME)].inverse()
        ring = np.linspace(0.0, 2.0 * math.pi, 24, endpoint=False)
        points, solids = [], []
        for gid, obj in enumerate(geom.geometryObjects):
            if model.frames[obj.parentFrame].name not in HAND_LINKS:
                continue
            shape = obj.geometry
            M = T_gripper_base * gdata.oMg[gid]
            if isinstance(shape, coal.Box):
                h = np.asarray(shape.halfSide)
                solids.append(_Solid(M.rotation.copy(), M.translation.copy(), h.copy(), 0.0))
                local = []
                for axis in range(3):  # the 4 edges along each axis
                    n = max(2, int(math.ceil(2 * h[axis] / 0.01)) + 1)
                    t = np.linspace(-h[axis], h[axis], n)
                    for a in (-1, 1):
                        for b in (-1, 1):
                            edge = np.zeros((n, 3))
                            edge[:, axis] = t
                            others = [k for k in range(3) if k != axis]
                            edge[:, others[0]] = a * h[others[0]]
                            edge[:, others[1]] = b * h[others[1]]
                            local.append(edge)
                local = np.vstack(local)
            elif isinstance(shape, coal.Cylinder):
                r, hl = shape.radius, shape.halfLength
                half = np.array([0.0, 0.0, hl])
                solids.append(_Solid(M.rotation.copy(), M.translation.copy(), half, float(r)))
                rim = np.column_stack([r * np.cos(ring), r * np.sin(ring)])
                zs = np.linspace(-hl, hl, max(2, int(math.ceil(2 * hl / 0.01)) + 1))
                local = np.vstack([np.column_stack([rim, np.full(len(ring), z)]) for z in zs])
            else:  # the Fetch's hand has boxes and cylinders only
                continue
            points.append(local @ M.rotation.T + M.translation)
        return np.vstack(points), solids

    def _kdtree(self, points: np.ndarray) -> cKDTree:
        """A k-d tree of an obstacle cloud, kept like the octrees (:meth:`_load_obstacles`)."""
        return _kept(self._kdtrees, self._cloud_key(points), lambda: cKDTree(points))

    def _fresh_ik(self) -> IKSolver:
        """The planner's IK solver as a new one would be (:meth:`IKSolver.reset`): each plan
        solves from the same state, so its result depends only on its inputs."""
        if self._ik is None:
            self._ik = make_ik(self.chain, self._ik_config)
        self._ik.reset()
        return self._ik

    def _load_obstacles(self, support, obstacles, target_obstacle, push_offset) -> None:
        """The support's slab, the environment, the obstacles and the target where the push
        leaves it, into the collision checker in one rebuild. The clouds' octrees are kept
        (by the clouds' bytes, up to :data:`_OCTREES_KEPT` of them) for the next plans: a
        decision plans many candidates against the same clouds, and the same cloud gives the
        same octree."""
        checker = self.checker
        T_slab = support.T_base_top.copy()
        T_slab[:3, 3] -= support.normal * (support.thickness / 2)
        size = [support.size[0], support.size[1], support.thickness]
        shapes = [(_TABLE, *checker.box_shape(_TABLE, T_slab, size))]
        moved = []
        if target_obstacle is not None:
            moved = [target_obstacle.translated(push_offset, _MOVED)]
        for obs in list(self._environment) + list(obstacles) + moved:
            if obs.is_box:
                shapes.append((obs.name, *checker.box_shape(obs.name, obs.T_base_box, obs.size)))
                continue
            tree = _kept(
                self._octrees,
                self._cloud_key(obs.points),
                lambda obs=obs: checker.cloud_shape(obs.name, obs.points),
            )
            shapes.append((obs.name, tree, pin.SE3.Identity()))
        checker.set_obstacles(shapes)

    def _candidates(self, direction, normal, point):
        cfg = self.config.push
        radial = point - self._shoulder_base
        radial -= normal * (radial @ normal)
        radial /= max(np.linalg.norm(radial), 1e-9)
        tilts = [cfg.max_tilt_rad * (k + 1) / cfg.tilt_steps for k in range(cfg.tilt_steps)]
        leans = [("vertical", 0.0, direction)]
        for t in tilts:
            leans.append((f"tilt {t:.2f} back", t, direction))
            if radial @ direction < 0.99:
                leans.append((f"tilt {t:.2f} out", t, radial))
        out = []
        # The narrow face first: in clutter the palm's 13 cm across the push often sweeps
        # the target's neighbours.
        for face, y_axis in (("narrow", direction), ("wide", np.cross(normal, direction))):
            for label, tilt, lean in leans:
                x = -math.cos(tilt) * normal + math.sin(tilt) * lean
                y = y_axis - x * (x @ y_axis)
                if np.linalg.norm(y) < 1e-6:
                    continue
                y /= np.linalg.norm(y)
                out.append(
                    _Candidate(f"{label}, {face} face", np.column_stack([x, y, np.cross(x, y)]))
                )
        return out

    def _gripper_pose(self, p_tool: np.ndarray, R: np.ndarray) -> np.ndarray:  # noqa: N803
        """T_chain_gripper of the tool point at ``p_tool`` (base frame), gripper rotation R."""
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = p_tool - R @ self._tool_in_gripper
        return self._T_chain_base @ T

    def _unwrap(self, q: np.ndarray, reference: np.ndarray) -> np.ndarray:
        """``q`` with continuous joints moved by 2 pi multiples to the nearest of ``reference``."""
        q = q.copy()
        c = self._continuous
        q[c] = reference[c] + np.mod(q[c] - reference[c] + math.pi, 2 * math.pi) - math.pi
        return q

    def _solve(
        self, ik, counters, p_tool, R, q_prev, stage, what, seed_chain=None, random_seed=False
    ):  # noqa: N803
        """Full robot configuration of the tool at ``p_tool`` seeded from ``q_prev`` (or
        ``seed_chain``, or the solver's random restarts with ``random_seed``)."""
        counters.ik += 1
        seed = self.chain.from_robot(q_prev) if seed_chain is None else seed_chain
        result = ik.solve(self._gripper_pose(p_tool, R), None if random_seed else seed)
        if not result.solved:
            raise _Refused(stage, UNREACHABLE, f"{what}: IK {result.reason} ({result.detail})")
        return self._unwrap(self.chain.to_robot(result.q, q_prev), q_prev)

    def _reach_slacks(self, counters, points, rotations) -> np.ndarray:
        """:meth:`ArmReach.slacks` of tool points with their gripper rotations."""
        P = np.asarray(points).reshape(-1, 3)
        R = np.asarray(rotations).reshape(-1, 3, 3)
        counters.reach += len(P)
        return self.reach.slacks(P - R @ self._tool_in_gripper, R)

    def _within_reach(self, counters, points, rotations, stage, what, slacks=None) -> None:
        """Refuse (unreachable) when a tool point of ``points`` with its gripper rotation
        (``slacks``: their :meth:`_reach_slacks`, when known) is beyond :attr:`reach` by more
        than ``reach_margin_m``: no IK could solve it."""
        slack = self._reach_slacks(counters, points, rotations) if slacks is None else slacks
        worst = float(np.min(slack))
        if worst < -self.config.push.reach_margin_m:
            raise _Refused(
                stage,
                UNREACHABLE,
                f"{what}: beyond the arm's reach (the wrist {-worst:.3f} m too far)",
            )

    def _hand_clear(self, counters, p_tool, R, clouds) -> None:  # noqa: N803
        """Refuse (collision) when a point of a cloud of ``clouds`` ((obstacle, k-d tree of
        its points) pairs) lies within ``collision_margin_m`` of one of the hand's shapes
        with the tool point at ``p_tool``, gripper rotation ``R``: the octree leaf holding
        it is that close too, so the full check would find it."""
        margin = self.config.push.collision_margin_m
        g = p_tool - R @ self._tool_in_gripper
        solids = self._hand_solids
        centres = np.array([g + R @ solid.t for solid in solids])
        inner = np.array([solid.inner for solid in solids]) + margin
        radii = np.array([solid.bound for solid in solids]) + margin

        def refuse(obs):
            return _Refused(
                0,
                COLLISION,
                f"the pre-push pose: the hand within {margin:.3f} m of {obs.name}",
                hand_only=True,
            )

        # First the nearest point to each shape's centre: inside its inscribed ball (grown
        # by the margin) is a hit at once (a hand inside a neighbour finds one there).
        for obs, tree in clouds:
            counters.hand_tests += 1
            nearest, _ = tree.query(centres, k=1, distance_upper_bound=float(inner.max()))
            if np.any(nearest < inner):
                raise refuse(obs)
        for obs, tree in clouds:
            near = tree.query_ball_point(centres, radii, return_sorted=False)
            for solid, idx in zip(solids, near, strict=True):
                if idx and float(solid.distances((obs.points[idx] - g) @ R).min()) < margin:
                    raise refuse(obs)

    def _check(self, counters, q, ignore, stage, what) -> None:
        counters.checks += 1
        report = self.checker.check(q, ignore=ignore)
        if report.in_collision:
            pairs = list(report.self_pairs) + list(report.obstacle_pairs)
            named = ", ".join(f"{a}-{'the support' if b == _TABLE else b}" for a, b in pairs[:3])
            hand_only = not report.self_pairs and all(
                link in HAND_LINKS for link, _ in report.obstacle_pairs
            )
            raise _Refused(stage, COLLISION, f"{what}: {named}", hand_only)

    def _cartesian(self, ik, counters, points, rotations, q0, s0, ignore, stage, what) -> _Path:
        """IK along tool points (after the first, whose configuration is ``q0``)."""
        cfg = self.config.push
        path = _Path([q0], [s0])
        q_prev, s = q0, s0
        # Each waypoint within the arm's reach before its IK (which would fail there).
        slacks = None
        if cfg.reach_prefilter and len(points) > 1:
            slacks = self._reach_slacks(counters, points[1:], rotations[1:])
        for k in range(1, len(points)):
            if slacks is not None:
                self._within_reach(
                    counters, points[k], rotations[k], stage, what, slacks[k - 1 : k]
                )
            q = self._solve(ik, counters, points[k], rotations[k], q_prev, stage, what)
            jump = np.max(np.abs(q - q_prev))
            if jump > cfg.max_joint_step_rad:
                raise _Refused(
                    stage, UNREACHABLE, f"{what}: the IK jumps {jump:.2f} rad between waypoints"
                )
            self._check(counters, q, ignore, stage, what)
            s += float(np.linalg.norm(points[k] - points[k - 1]))
            path.q.append(q)
            path.s.append(s)
            q_prev = q
        return path

    def _transit_collides(self, counters, qa, qb, ignore) -> bool:
        cfg = self.config.push
        steps = int(math.ceil(np.max(np.abs(qb - qa)) / cfg.transit_resolution_rad))
        for k in range(1, steps):
            counters.checks += 1
            if self.checker.check(qa + (qb - qa) * (k / steps), ignore=ignore).in_collision:
                return True
        return False

    def _transit(self, ik, counters, qa, qb, p_via, R, ignore, stage, what, q_near):  # noqa: N803
        """Joint moves from ``qa`` to ``qb``: direct, or through the via pose at ``p_via``
        (solved from ``q_near``, the end above the target)."""
        if not self._transit_collides(counters, qa, qb, ignore):
            return [[qa, qb]]
        q_via = self._solve(ik, counters, p_via, R, q_near, stage, f"{what} via pose")
        self._check(counters, q_via, ignore, stage, f"{what} via pose")
        if self._transit_collides(counters, qa, q_via, ignore) or self._transit_collides(
            counters, q_via, qb, ignore
        ):
            raise _Refused(stage, COLLISION, f"{what}: no collision-free joint move (via too)")
        return [[qa, q_via], [q_via, qb]]

    def _joint_moves(self, legs, label) -> list[JointTrajectory]:
        return [
            time_parameterise(np.array(leg), self._v_limits, self._a_limits, label=label)
            for leg in legs
        ]

    def _timed(self, path: _Path, speed: float, label: str) -> JointTrajectory:
        motion = self.config.motion
        return time_parameterise(
            np.array(path.q),
            self._v_limits,
            self._a_limits,
            s=np.array(path.s),
            speed=speed,
            accel=motion.tool_acceleration,
            label=label,
        )

    def _try_candidate(
        self,
        cand: _Candidate,
        ik: IKSolver,
        counters: _Counters,
        support: SupportRect,
        obstacles,
        target_obstacle: Obstacle | None,
        point: np.ndarray,
        is_target: bool,
        direction: np.ndarray,
        distance: float,
        speed: float,
        height: float,
        rotation: float,
        q_start: np.ndarray,
        obstacle_top: float,
        load_obstacles,
        clouds,
        target_extent,
        may_touch: tuple[str, ...] = (),
    ):
        """One orientation candidate's motion, or :class:`_Refused`; ``obstacle_top`` is
        the tallest obstacle's height above the support (0 without obstacles);
        ``load_obstacles()`` puts the obstacles into the collision checker (before the first
        check: a candidate the tests before any IK refuse never needs them); ``clouds()``
        gives the cloud obstacles with their k-d trees (:meth:`_hand_clear`);
        ``target_extent`` is how far the target's points reach back from ``point`` along
        ``direction`` and their top above the support (None without a target obstacle)."""
        cfg = self.config.push
        normal = support.normal
        R0 = cand.R_base_gripper
        hand = (self._hand_points - self._tool_in_gripper) @ R0.T  # relative to the tool point
        hand_up = hand @ normal
        ground = support.from_plane(support.to_plane(point)[0])  # the point on the plane

        # 1. Where the tool point starts, and the line.
        if is_target:
            obj_back, top = (0.0, height) if target_extent is None else target_extent
            low = hand_up + height < top + cfg.collision_margin_m
            hand_front = float(np.max(hand[low] @ direction)) if low.any() else 0.0
            standoff = obj_back + max(hand_front, 0.0) + cfg.contact_gap_m
            p_start = ground + normal * height - direction * standoff
            length = distance + cfg.contact_gap_m
        else:
            p_start = ground + normal * height
            length = distance
        n_line = max(1, int(math.ceil(length / cfg.line_step_m)))
        s_line = np.linspace(0.0, length, n_line + 1)
        line_points, line_rots = [], []
        for s in s_line:
            p = p_start + direction * s
            R = R0
            if rotation:
                turn = _rotation_about(normal, rotation * s / length)
                centre = ground + direction * max(0.0, s - cfg.contact_gap_m)
                p = centre + turn @ (p - centre)
                R = turn @ R0
            line_points.append(p)
            line_rots.append(R)

        # 2. Heights of the approach: the hand's lowest point above the tallest obstacle.
        lift = obstacle_top + cfg.approach_clearance_m - float(np.min(hand_up)) - height
        lift = max(lift, cfg.approach_clearance_m)
        vstep = 3.0 * cfg.line_step_m
        n_up = max(1, int(math.ceil(lift / vstep)))
        ups = np.linspace(0.0, lift, n_up + 1)

        all_in = (_MOVED,)
        without_target = all_in
        if target_obstacle is not None:  # the hand touches it; the rest of the arm may not
            without_target = (*all_in, *_touched_by_hand(target_obstacle.name))
        for name in may_touch:  # neighbours the hand may brush on the line
            without_target = (*without_target, *_touched_by_hand(name))
        back = () if target_obstacle is None else (target_obstacle.name,)

        # Before any IK: every waypoint within the arm's reach (a necessary condition).
        # A quick test before any IK: the hand's shape at the pre-push pose inside another
        # box means a collision (the full check below catches the rest).
        hand_at_start = hand + line_points[0]
        for obs in (*obstacles, *self._environment):
            if obs.is_box and obs is not target_obstacle and _inside_box(hand_at_start, obs):
                raise _Refused(0, COLLISION, f"the pre-push pose: the hand inside {obs.name}")

        # Before any IK, where the pre-push pose's would fail: within the arm's reach (a
        # necessary condition; _cartesian tests the other waypoints before their IK).
        if cfg.reach_prefilter:
            self._within_reach(counters, line_points[:1], line_rots[:1], 0, "the pre-push pose")

        # Before any IK: the hand at the pre-push pose clear of the clouds (the pose alone
        # decides where the hand is: no arm configuration avoids a point inside it).
        if cfg.hand_prefilter:
            self._hand_clear(counters, line_points[0], R0, clouds())

        # 3. The pre-push pose: IK from the rest pose first, then random seeds.
        load_obstacles()
        q_pre, last = None, None
        for attempt in range(cfg.ik_attempts):
            # The rest pose first; then the solver's own random restarts (seed None).
            seed = self.chain.from_robot(q_start) if attempt == 0 else None
            try:
                q = self._solve(
                    ik,
                    counters,
                    line_points[0],
                    line_rots[0],
                    q_start,
                    0,
                    "the pre-push pose",
                    seed_chain=seed,
                    random_seed=attempt > 0,
                )
                self._check(counters, q, all_in, 0, "the pre-push pose")
            except _Refused as refused:
                last = refused
                if refused.reason != COLLISION:  # the solver already restarted at random
                    break
                if refused.hand_only and cfg.hand_prefilter:  # no other solution helps
                    break
                continue
            q_pre = q
            break
        if q_pre is None:
            assert last is not None
            raise last

        # 4. The line (the target may be touched), the descent and the retract.
        line = self._cartesian(
            ik, counters, line_points, line_rots, q_pre, 0.0, without_target, 1, "the push line"
        )
        down_points = [line_points[0] + normal * u for u in ups]
        down = self._cartesian(
            ik, counters, down_points, [R0] * len(ups), q_pre, 0.0, all_in, 2, "the descent"
        )
        R_end = line_rots[-1]
        up_points = [line_points[-1] + normal * u for u in ups]
        up = self._cartesian(
            ik,
            counters,
            up_points,
            [R_end] * len(ups),
            line.q[-1],
            0.0,
            without_target,
            3,
            "the retract",
        )

        # 5. Joint moves from the rest pose through the untucked pose to above the target,
        # and back (the target then where the push leaves it).
        q_high, q_top = down.q[-1], up.q[-1]
        q_out = self._unwrap(self.q_untucked(q_start), q_start)
        if self._transit_collides(counters, q_start, q_out, all_in):
            raise _Refused(4, COLLISION, "approach: the move out of the rest pose collides")
        via_down = down_points[-1] + normal * cfg.via_height_m
        approach = [[q_start, q_out]]
        approach += self._transit(
            ik, counters, q_out, q_high, via_down, R0, all_in, 4, "approach", q_high
        )
        q_in = self._unwrap(self.q_untucked(q_start), q_top)
        q_home = self._unwrap(self.q_rest, q_in)
        via_up = up_points[-1] + normal * cfg.via_height_m
        back_legs = self._transit(
            ik, counters, q_top, q_in, via_up, R_end, back, 4, "return", q_top
        )
        if self._transit_collides(counters, q_in, q_home, back):
            raise _Refused(4, COLLISION, "return: the move into the rest pose collides")
        back_legs.append([q_in, q_home])
        motion = self.config.motion
        descend = _Path(down.q[::-1], [down.s[-1] - s for s in down.s[::-1]])
        trajectories = (
            self._joint_moves(approach, "approach")
            + [self._timed(descend, motion.vertical_speed, "descend")]
            + [self._timed(line, speed, "push")]
            + [self._timed(up, motion.vertical_speed, "retract")]
            + self._joint_moves(back_legs, "return")
        )
        return trajectories, (line_points[0], line_points[-1])
