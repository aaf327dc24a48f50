"""What pushes the objects of a :class:`~gtsam_ip.sim.world.World`: the actuator interface
and its two implementations, the floating finger and the Fetch's arm.

An :class:`Actuator` is built by the world after the objects (a fixed creation order keeps
the physics deterministic), owns its pybullet bodies, and acts through the world's step-wise
API: it steps the physics with :meth:`World.step` and renders with :meth:`World.render`.
Between actions it is out of the camera's view: the finger parked far above the table, the
arm in the tuck pose.

- :class:`Finger`: today's pusher, a vertical cylinder held by a fixed constraint whose target
  moves along a straight line each step with a bounded force (api_notes: it slides objects
  realistically; a teleported pusher would penetrate). It can push, not grasp.
- :class:`FetchArm`: ``robot/fetch/fetch.urdf`` loaded at the scene's ``robot.base`` pose (fixed
  base), every joint position-controlled within its URDF effort limit along joint trajectories
  timed within the velocity and acceleration limits (:mod:`gtsam_ip.robot.trajectory`); the
  fingers open and close with a force limit (``WorldConfig.gripper_force_n``). Pushes are
  planned by :class:`gtsam_ip.robot.push.PushPlanner` from the world's ground truth (object
  boxes, the table) in the robot's base frame; a refused push moves nothing.
"""

from __future__ import annotations

import abc
import logging
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from gtsam_ip.errors import ConfigError
from gtsam_ip.geometry import R_to_quat_xyzw, inv_T
from gtsam_ip.sim.scene import ROBOT_JOINT_NAMES, ObjectPushSpec, PushSpec
from gtsam_ip.types import ROBOT_MASK_VALUE, RGBDFrame

if TYPE_CHECKING:
    from gtsam_ip.robot.config import RobotConfig
    from gtsam_ip.robot.push import GraspPlan, Obstacle, PushPlan, SupportRect
    from gtsam_ip.robot.trajectory import JointTrajectory
    from gtsam_ip.sim.world import World

log = logging.getLogger(__name__)

#: Instance-mask value of the finger's pixels (the value of table and background, as before
#: the robot came: finger recordings keep their masks).
FINGER_MASK_VALUE = -1
#: Instance-mask value of the Fetch's pixels (gtsam_ip.types): its own, never an object's
#: index. It is the largest value the recordings' 16-bit masks hold (stored as value + 1:
#: 0 = none), so it survives every sequence format; a negative value below -1 would not.


@dataclass
class PushResult:
    """What a push did: frames rendered during it, whether it ran (``completed``; else
    ``reason`` says why), its simulated time, and for the arm the plan (``plan``: the chosen
    direction, distance, shortening, trajectories)."""

    frames: list[RGBDFrame] = field(default_factory=list)
    completed: bool = True
    reason: str = ""
    duration_s: float = 0.0
    plan: PushPlan | None = None


@dataclass
class GraspResult:
    """What a grasp did: ``holding`` when the closed fingers stopped on something (their
    opening ``finger_gap_m`` above ``WorldConfig.grasp_min_gap_m``); ``completed`` False when
    it was refused (``reason``) and nothing moved."""

    completed: bool
    holding: bool = False
    finger_gap_m: float = 0.0
    reason: str = ""
    duration_s: float = 0.0


def push_steps(push: PushSpec | ObjectPushSpec, time_step_s: float) -> int:
    """Physics steps of a push's straight-line motion at its nominal distance and speed."""
    return max(1, round(push.distance / (push.speed * time_step_s)))


class Actuator(abc.ABC):
    """Moves to act on the world's objects; out of view between actions."""

    #: ``"finger"`` or ``"arm"`` (the scene's ``pusher``).
    kind = ""
    #: The instance-mask value of its pixels.
    mask_value = -1

    def __init__(self, world: World):
        self.world = world

    @property
    @abc.abstractmethod
    def bodies(self) -> tuple[int, ...]:
        """Its pybullet bodies (for the instance mask)."""

    @abc.abstractmethod
    def push(
        self,
        push: PushSpec | ObjectPushSpec,
        render_steps: list[int] | tuple[int, ...] = (),
        T_world_cam: np.ndarray | None = None,  # noqa: N803
    ) -> PushResult:
        """Execute a push, return out of view and let the scene settle. After each step of
        the straight-line motion listed in ``render_steps`` a frame is rendered."""

    def joint_positions(self) -> dict[str, float]:
        """Joint positions by name (none for the finger)."""
        return {}

    def _no(self, what: str) -> ConfigError:
        return ConfigError(
            f"{self.world.scene.label}: the {self.kind} cannot {what} (use pusher: arm)"
        )

    def move(self, q: np.ndarray) -> float:
        raise self._no("move to a joint configuration")

    def grasp(self, T_world_gripper: np.ndarray, **kwargs) -> GraspResult:  # noqa: N803
        raise self._no("grasp")

    def set_gripper(self, opening_m: float) -> float:
        raise self._no("open or close a gripper")


# ------------------------------------------------------------------------------- finger


class Finger(Actuator):
    """The floating finger (module docstring)."""

    kind = "finger"
    mask_value = FINGER_MASK_VALUE

    def __init__(self, world: World):
        super().__init__(world)
        p, c, cfg = world._p, world.client, world.config
        col = p.createCollisionShape(
            p.GEOM_CYLINDER,
            radius=cfg.finger_radius_m,
            height=cfg.finger_length_m,
            physicsClientId=c,
        )
        vis = p.createVisualShape(
            p.GEOM_CYLINDER,
            radius=cfg.finger_radius_m,
            length=cfg.finger_length_m,
            rgbaColor=[0.2, 0.2, 0.22, 1],
            physicsClientId=c,
        )
        park = self.park_position()
        body = p.createMultiBody(cfg.finger_mass_kg, col, vis, park, physicsClientId=c)
        p.changeDynamics(body, -1, lateralFriction=cfg.finger_friction, physicsClientId=c)
        cid = p.createConstraint(
            body, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0], park, physicsClientId=c
        )
        p.changeConstraint(cid, park, maxForce=cfg.finger_max_force_n, physicsClientId=c)
        self.body, self.constraint = body, cid

    @property
    def bodies(self) -> tuple[int, ...]:
        return (self.body,)

    def park_position(self) -> list[float]:
        return [0.0, 0.0, self.world.config.park_distance_m]

    def position(self) -> np.ndarray:
        w = self.world
        xyz, _ = w._p.getBasePositionAndOrientation(self.body, physicsClientId=w.client)
        return np.array(xyz)

    def _set(self, xyz: np.ndarray, teleport: bool = False) -> None:
        w = self.world
        p, c = w._p, w.client
        pos = [float(v) for v in xyz]
        if teleport:
            p.resetBasePositionAndOrientation(self.body, pos, [0, 0, 0, 1], physicsClientId=c)
            p.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0], physicsClientId=c)
        p.changeConstraint(
            self.constraint,
            pos,
            [0, 0, 0, 1],
            maxForce=w.config.finger_max_force_n,
            physicsClientId=c,
        )

    def _move(
        self,
        a: np.ndarray,
        b: np.ndarray,
        n: int,
        render_steps: set[int] | None = None,
        T_world_cam: np.ndarray | None = None,  # noqa: N803
    ) -> list[RGBDFrame]:
        """Drive the finger's constraint target from ``a`` to ``b`` in ``n`` equal steps."""
        frames = []
        for k in range(1, n + 1):
            self._set(a + (b - a) * (k / n))
            self.world.step()
            if render_steps and k in render_steps:
                frames.append(self.world.render(T_world_cam))
        return frames

    def _blocked(self, xyz: np.ndarray) -> str | None:
        """Name of an object the finger would penetrate at ``xyz``, if any."""
        w = self.world
        p, c = w._p, w.client
        self._set(xyz, teleport=True)
        for name, body in zip(w.object_names, w.object_ids, strict=True):
            pts = p.getClosestPoints(self.body, body, 0.0, physicsClientId=c)
            if any(pt[8] < -w.config.overlap_tolerance_m for pt in pts):
                return name
        return None

    def push(self, push, render_steps=(), T_world_cam=None) -> PushResult:  # noqa: N803
        """The finger comes down at the push start, ``finger_clearance_m`` above the tallest
        object, moves ``push.distance`` along the direction at ``push.speed``, lifts and is
        parked. A start inside an object skips the push (logged, ``completed`` False): its
        time passes with the finger parked and its frames are rendered."""
        w = self.world
        cfg = w.config
        if not isinstance(push, PushSpec):
            raise ConfigError(
                f"{w.scene.label}: the finger pushes from a start point; a push of object "
                f"{push.object!r} needs pusher: arm"
            )
        t0 = w.sim_time_s
        half = cfg.finger_length_m / 2
        z_push = push.height
        z_high = max(w.objects_top_z(), z_push) + cfg.finger_clearance_m + half
        start = np.array([push.start[0], push.start[1], z_push])
        end = np.array([*push.end, z_push])
        blocked = self._blocked(start)
        if blocked is not None:
            park = np.array(self.park_position())
            self._set(park, teleport=True)
            reason = f"the push start {tuple(push.start)} is inside object {blocked!r}"
            log.warning("%s: push skipped: %s", w.scene.label, reason)
            # Let the push's time pass with the finger parked, so that the frames keep their
            # count and their timestamps keep increasing.
            frames = self._move(
                park, park, push_steps(push, cfg.time_step_s), set(render_steps), T_world_cam
            )
            return PushResult(
                frames=frames, completed=False, reason=reason, duration_s=w.sim_time_s - t0
            )
        high_start = np.array([start[0], start[1], z_high])
        self._set(high_start, teleport=True)
        vertical_steps = max(
            1, round((z_high - z_push) / (cfg.finger_vertical_speed * cfg.time_step_s))
        )
        self._move(high_start, start, vertical_steps)
        frames = self._move(
            start, end, push_steps(push, cfg.time_step_s), set(render_steps), T_world_cam
        )
        self._move(end, np.array([end[0], end[1], z_high]), vertical_steps)
        self._set(np.array(self.park_position()), teleport=True)
        w.settle()
        return PushResult(frames=frames, duration_s=w.sim_time_s - t0)


# ---------------------------------------------------------------------------------- arm


class FetchArm(Actuator):
    """The Fetch in pybullet (module docstring). The robot rests with the arm tucked
    (:func:`gtsam_ip.robot.model.fetch_tuck`), fingers closed, the torso and head at the
    scene's values; ``q_rest`` is that configuration in the model's joint order."""

    kind = "arm"
    mask_value = ROBOT_MASK_VALUE

    def __init__(self, world: World, robot_config: RobotConfig):
        from gtsam_ip.robot.kinematics import Kinematics
        from gtsam_ip.robot.model import FETCH_GRIPPER_JOINTS, FETCH_URDF, fetch_tuck, load_fetch
        from gtsam_ip.robot.push import PushPlanner

        super().__init__(world)
        spec = world.scene.robot
        assert spec is not None  # the scene parser requires it for pusher: arm
        self.robot = load_fetch()
        self._kinematics = Kinematics(self.robot)
        self.robot_config = robot_config
        head = dict(zip(ROBOT_JOINT_NAMES, spec.joint_positions, strict=True))
        self.q_rest = fetch_tuck(self.robot, self.robot.configuration(head))
        self.T_world_base = spec.T_world_base(world.scene.table.height)
        self.T_base_world = inv_T(self.T_world_base)
        p, c, cfg = world._p, world.client, world.config
        self.body = p.loadURDF(
            str(FETCH_URDF),
            basePosition=self.T_world_base[:3, 3].tolist(),
            baseOrientation=R_to_quat_xyzw(self.T_world_base[:3, :3]).tolist(),
            useFixedBase=True,
            flags=p.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=c,
        )
        self._joint_index: dict[str, int] = {}
        self._links: list[int] = [-1]
        for j in range(p.getNumJoints(self.body, physicsClientId=c)):
            info = p.getJointInfo(self.body, j, physicsClientId=c)
            self._links.append(j)
            if info[2] != p.JOINT_FIXED:
                self._joint_index[info[1].decode()] = j
        missing = set(self.robot.joint_names) - set(self._joint_index)
        if missing:
            raise ConfigError(f"{FETCH_URDF}: pybullet finds no joints {sorted(missing)}")
        self._bullet_joints = [self._joint_index[n] for n in self.robot.joint_names]
        self._forces = self.robot.model.effortLimit.copy()
        self._fingers = [self.robot.joint_index(n) for n in FETCH_GRIPPER_JOINTS]
        self._forces[self._fingers] = cfg.gripper_force_n
        for link in self._links:
            p.changeDynamics(self.body, link, lateralFriction=cfg.robot_friction, physicsClientId=c)
        for name, j in zip(self.robot.joint_names, self._bullet_joints, strict=True):
            p.resetJointState(
                self.body, j, float(self.q_rest[self.robot.joint_index(name)]), physicsClientId=c
            )
        self._target = self.q_rest.copy()
        self._command(self._target, np.zeros(self.robot.n))
        self.planner = PushPlanner(self.q_rest, self.robot, robot_config)

    @property
    def bodies(self) -> tuple[int, ...]:
        return (self.body,)

    # ---------------------------------------------------------------- joint-level control

    def joint_positions(self) -> dict[str, float]:
        w = self.world
        states = w._p.getJointStates(self.body, self._bullet_joints, physicsClientId=w.client)
        return {n: float(s[0]) for n, s in zip(self.robot.joint_names, states, strict=True)}

    def link_transforms(self) -> list[tuple[str, str, np.ndarray, bool]]:
        """The link tree at the measured configuration (``Kinematics.link_transforms``)."""
        return self._kinematics.link_transforms(self.q())

    def finger_links(self) -> list[int]:
        """pybullet link indices of the two gripper fingers."""
        from gtsam_ip.robot.model import FETCH_GRIPPER_JOINTS

        return [self._joint_index[n] for n in FETCH_GRIPPER_JOINTS]

    def q(self) -> np.ndarray:
        """The measured configuration (model joint order)."""
        return np.array(list(self.joint_positions().values()))

    def _command(self, q: np.ndarray, qd: np.ndarray) -> None:
        w = self.world
        cfg = w.config
        n = self.robot.n
        w._p.setJointMotorControlArray(
            self.body,
            self._bullet_joints,
            w._p.POSITION_CONTROL,
            targetPositions=[float(v) for v in q],
            targetVelocities=[float(v) for v in qd],
            forces=[float(v) for v in self._forces],
            positionGains=[cfg.arm_position_gain] * n,
            velocityGains=[cfg.arm_velocity_gain] * n,
            physicsClientId=w.client,
        )

    def _run(
        self,
        trajectory: JointTrajectory,
        render_steps: set[int] | None = None,
        T_world_cam: np.ndarray | None = None,  # noqa: N803
        min_steps: int = 0,
    ) -> list[RGBDFrame]:
        """Follow ``trajectory`` (full robot configurations), holding its end for at least
        ``min_steps`` steps in all; render after the listed steps (counted from 1)."""
        w = self.world
        dt = w.config.time_step_s
        steps = max(int(math.ceil(trajectory.duration / dt)), min_steps, 1)
        frames = []
        for k in range(1, steps + 1):
            q, qd = trajectory.sample(k * dt)
            self._command(q, qd)
            w.step()
            if render_steps and k in render_steps:
                frames.append(w.render(T_world_cam))
        self._target = trajectory.end.copy()
        return frames

    def _hold(self, steps: int) -> None:
        """Keep commanding the current target for ``steps`` physics steps."""
        for _ in range(max(0, int(steps))):
            self._command(self._target, np.zeros(self.robot.n))
            self.world.step()

    def move(self, q: np.ndarray) -> float:
        """Move to the full configuration ``q`` along a joint-space line timed within the
        limits (no collision check: see the planner for that); return the time taken."""
        from gtsam_ip.robot.trajectory import time_parameterise

        q = self.robot.check(q)
        t0 = self.world.sim_time_s
        planner = self.planner
        traj = time_parameterise(
            np.vstack([self._target, q]),
            planner.velocity_limits,
            planner.acceleration_limits,
            label="move",
        )
        self._run(traj)
        return self.world.sim_time_s - t0

    def follow_head(
        self,
        trajectory: JointTrajectory,
        render_steps: set[int] | None = None,
        T_world_cam: np.ndarray | None = None,  # noqa: N803
    ) -> list[RGBDFrame]:
        """Drive the head chain (torso lift, head pan and tilt: ``trajectory`` over
        :data:`~gtsam_ip.sim.scene.ROBOT_JOINT_NAMES`) along ``trajectory`` under position
        control, every other joint holding its command; render after the listed steps. The
        rest pose takes the new head (a tuck keeps it) and the push planner is rebuilt for it
        (its arm chain hangs from the torso, its IK holds the head): ``planner`` is a new
        object afterwards, with the same environment."""
        from gtsam_ip.robot.push import PushPlanner
        from gtsam_ip.sim.head import head_move_steps

        w = self.world
        dt = w.config.time_step_s
        index = [self.robot.joint_index(n) for n in ROBOT_JOINT_NAMES]
        q, qd = self._target.copy(), np.zeros(self.robot.n)
        frames = []
        for k in range(1, head_move_steps(trajectory, dt) + 1):
            q[index], qd[index] = trajectory.sample(k * dt)
            self._command(q, qd)
            w.step()
            if render_steps and k in render_steps:
                frames.append(w.render(T_world_cam))
        self._target[index] = trajectory.end
        self._command(self._target, np.zeros(self.robot.n))
        self.q_rest[index] = trajectory.end
        environment = self.planner.environment
        self.planner = PushPlanner(self.q_rest, self.robot, self.robot_config)
        self.planner.set_environment(environment)
        return frames

    def set_gripper(self, opening_m: float) -> float:
        """Open (each finger ``opening_m`` from the centre, up to 0.05) or close (0) the
        fingers at their URDF speed under the force limit; return the opening reached."""
        from gtsam_ip.robot.trajectory import time_parameterise

        planner = self.planner
        q = self._target.copy()
        lo, hi = self.robot.lower[self._fingers], self.robot.upper[self._fingers]
        q[self._fingers] = np.clip(opening_m, lo, hi)
        traj = time_parameterise(
            np.vstack([self._target, q]),
            planner.velocity_limits,
            planner.acceleration_limits,
            label="gripper",
        )
        dt = self.world.config.time_step_s
        hold = round(self.world.config.gripper_hold_s / dt)
        self._run(traj, min_steps=int(math.ceil(traj.duration / dt)) + hold)
        return float(np.mean(self.q()[self._fingers]))

    def grasp(
        self,
        T_world_gripper: np.ndarray,  # noqa: N803
        approach_m: float = 0.1,
        lift_m: float = 0.1,
        opening_m: float = 0.05,
        target: str | None = None,
        hold_s: float = 0.0,
    ) -> GraspResult:
        """Plan (against the world's object boxes) and execute a grasp (:meth:`World.grasp`);
        a refused plan moves nothing."""
        w = self.world
        plan = self.planner.plan_grasp(
            self.T_base_world @ T_world_gripper,
            self.support(),
            self.obstacles(),
            target_name=target,
            approach_m=approach_m,
            lift_m=lift_m,
            opening_m=opening_m,
            q_start=self.q(),
        )
        if not plan.ok:
            log.warning("%s: grasp refused (%s): %s", w.scene.label, plan.reason, plan.detail)
            return GraspResult(False, reason=f"{plan.reason}: {plan.detail}")
        return self.execute_grasp(plan, hold_s)

    def execute_grasp(self, plan: GraspPlan, hold_s: float = 0.0) -> GraspResult:
        """Execute a planned grasp: open the fingers to the plan's opening, approach and reach
        in, close under the force limit, lift, and hold ``hold_s`` (s). The arm stays there
        holding; :meth:`set_gripper` releases."""
        if not plan.ok:
            raise ConfigError(f"{self.world.scene.label}: a refused grasp plan cannot run")
        w = self.world
        t0 = w.sim_time_s
        self.set_gripper(plan.opening_m)
        for traj in plan.trajectory("approach") + plan.trajectory("reach"):
            self._run(traj)
        self.set_gripper(0.0)
        for traj in plan.trajectory("lift"):
            self._run(traj)
        self._hold(round(hold_s / w.config.time_step_s))
        gap = float(np.mean(self.q()[self._fingers]))
        holding = gap > w.config.grasp_min_gap_m
        return GraspResult(True, holding, gap, "", w.sim_time_s - t0)

    def undo_grasp(self, plan: GraspPlan) -> float:
        """After :meth:`execute_grasp`: lower the hand back along the lift (putting down
        what it still holds), open the fingers, back out along the reach and return along
        the plan's approach, reversed, to where it started (the rest pose); return the
        simulated time. The way back is the plan's own, checked against the scene when it
        was planned: a joint-space line from the pre-grasp pose to the tuck sweeps through
        the objects beside the grasped one and throws them off the table."""
        from gtsam_ip.robot.trajectory import reversed_trajectory

        w = self.world
        t0 = w.sim_time_s
        for traj in reversed(plan.trajectory("lift")):
            self._run(reversed_trajectory(traj))
        self.set_gripper(plan.opening_m)
        for traj in reversed(plan.trajectory("approach") + plan.trajectory("reach")):
            self._run(reversed_trajectory(traj))
        return w.sim_time_s - t0

    # ---------------------------------------------------------------------- the planner

    def support(self) -> SupportRect:
        """The table top in the base frame."""
        from gtsam_ip.robot.push import SupportRect

        table = self.world.scene.table
        return SupportRect(self.T_base_world, tuple(table.size), thickness=table.height)

    def obstacles(self) -> list[Obstacle]:
        """Every object's bounding box (its visual mesh's, in its frame) in the base frame."""
        from gtsam_ip.robot.push import Obstacle

        out = []
        for name in self.world.object_names:
            T_world_box, size = self.world.object_box(name)
            out.append(Obstacle.box(name, self.T_base_world @ T_world_box, size))
        return out

    def set_room(self, parts) -> None:
        """The room's walls, ceiling and furniture (``meshes.StaticPart``: their collision
        boxes) as the planner's environment, checked in every plan. The floor is left out:
        the base stands on it, and the table's slab keeps the arm above it."""
        from gtsam_ip.robot.push import Obstacle

        env = []
        for part in parts:
            if part.name == "floor":
                continue
            for k, (centre, half) in enumerate(part.boxes):
                T_part_box = np.eye(4)  # noqa: N806
                T_part_box[:3, 3] = centre
                T = self.T_base_world @ part.T_world_part @ T_part_box  # noqa: N806
                env.append(Obstacle.box(f"room {part.name} {k}", T, 2.0 * np.asarray(half)))
        self.planner.set_environment(env)

    def plan(self, push: PushSpec | ObjectPushSpec, rng: np.random.Generator) -> PushPlan:
        """The plan of a scene push from the world's current state."""
        support = self.support()
        obstacles = self.obstacles()
        q_now = self.q()
        common = dict(distance=push.distance, speed=push.speed, height=push.height, q_start=q_now)
        if isinstance(push, PushSpec):
            start = self.T_base_world @ np.array([push.start[0], push.start[1], 0.0, 1.0])
            return self.planner.plan(
                math.radians(push.direction_deg), support, obstacles, start=start[:3], **common
            )
        names = [o.name for o in obstacles]
        target = obstacles[names.index(push.object)]
        common.update(rotation=math.radians(push.rotation_deg), target_name=push.object)
        if push.direction_deg is None:
            others = np.array([o.centroid for o in obstacles if o.name != push.object])
            return self.planner.plan_potential(
                target.centroid, others.reshape(-1, 3), support, rng, obstacles, **common
            )
        return self.planner.plan(
            math.radians(push.direction_deg),
            support,
            obstacles,
            target=target.centroid,
            **common,
        )

    def push(self, push, render_steps=(), T_world_cam=None, plan=None) -> PushResult:  # noqa: N803
        """Plan the push (unless ``plan`` is given) and execute it: from the tuck out to
        above the target, down, along the line (frames after the listed steps of it; a line
        shorter than the last listed step holds its end until then), up, back to the tuck,
        then settle. A refused plan moves nothing: the push's nominal time passes without
        physics steps, the listed frames rendered at that pace."""
        w = self.world
        dt = w.config.time_step_s
        t0 = w.sim_time_s
        if plan is None:
            plan = self.plan(push, w.push_rng)
        if not plan.ok:
            log.warning("%s: push refused (%s): %s", w.scene.label, plan.reason, plan.detail)
            frames = []
            steps = push_steps(push, dt)
            done = 0
            for k in sorted(set(render_steps)):
                w.sim_time_s += (k - done) * dt
                done = k
                frames.append(w.render(T_world_cam))
            w.sim_time_s += max(steps - done, 0) * dt
            reason = f"{plan.reason}: {plan.detail}"
            return PushResult(frames, False, reason, w.sim_time_s - t0, plan)
        if plan.shortened:
            log.info("%s: push shortened to %.3f m", w.scene.label, plan.distance_m)
        frames: list[RGBDFrame] = []
        render = set(render_steps)
        for traj in plan.trajectories:
            if traj.label == "push":
                frames += self._run(traj, render, T_world_cam, max(render, default=0))
            else:
                self._run(traj)
        w.settle()
        return PushResult(frames, True, "", w.sim_time_s - t0, plan)
