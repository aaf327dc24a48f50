"""Configuration of the robot's inverse kinematics, collision checks, motions and pushes.

The IK defaults were tuned on 1,000 random reachable tabletop targets per arm (Fetch, Panda,
UR5, TIAGo; ``tools/bench_ik.py``); the tolerances are TRAC-IK's usual epsilon, so both
backends answer the same question.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from gtsam_ip.config import ConfigSection, bounded


@dataclass(frozen=True)
class IKConfig(ConfigSection):
    """Inverse kinematics of a chain's tip frame: tolerances, budget, step rule, restarts."""

    backend: str = bounded(
        "pinocchio",
        choices=("pinocchio", "tracik"),
        doc="pinocchio: the project's damped Newton solver on Pinocchio's kinematics "
        "(gtsam_ip.robot.ik); tracik: TRAC-IK through pytracik, for comparison.",
    )
    position_tolerance_m: float = bounded(
        1e-5,
        1e-9,
        0.1,
        doc="Solved when no coordinate of the tip's position error (base frame) exceeds this "
        "(metres); the error's norm is then at most sqrt(3) times it. TRAC-IK's test.",
    )
    rotation_tolerance_rad: float = bounded(
        1e-5,
        1e-9,
        1.0,
        doc="Solved when no coordinate of the rotation error vector (log of R_target R^T, base "
        "frame) exceeds this (radians). TRAC-IK takes the smaller of the two tolerances as "
        "its epsilon.",
    )
    time_budget_s: float = bounded(
        0.005,
        1e-4,
        10.0,
        doc="Time for one solve, restarts included (TRAC-IK's usual 5 ms timeout). The "
        "pinocchio backend checks it between attempts, so it may overrun by one attempt "
        "(~0.1-1 ms).",
    )
    max_restarts: int = bounded(
        0,
        0,
        100000,
        doc="pinocchio backend: when above 0, a solve gives up after this many restarts and "
        "the time budget is not used, so that the same inputs give the same answer however "
        "busy the machine is (0: restarts until the time budget is spent).",
    )
    seed: int = bounded(
        0,
        0,
        2**31 - 1,
        doc="Seed of the restart configurations (pinocchio backend): each solve draws its "
        "restarts from a pool of random configurations at an offset taken from this seed's "
        "generator, so a solve's restarts do not depend on how earlier solves went.",
    )
    rotation_weight_m: float = bounded(
        0.5,
        1e-3,
        100.0,
        doc="Metres that one radian of rotation error counts as in the least-squares step and "
        "the error measure E = |dp|^2 + (w |dtheta|)^2.",
    )
    damping: float = bounded(
        0.03,
        0.0,
        10.0,
        doc="Levenberg-Marquardt damping proportional to the error: lambda = damping * E + "
        "damping_floor, E in m^2 (Sugihara's rule: long steps far from the target stay "
        "damped, the step becomes Gauss-Newton near it). 0.01-0.1 did about as well.",
    )
    damping_floor: float = bounded(
        1e-8,
        0.0,
        1.0,
        doc="Constant part of the damping. Keep it tiny: 1e-4 made attempts that pass near a "
        "singularity (UR5's wrist) creep at 2 % per iteration, up to 2,000 iterations.",
    )
    attempt_iterations: int = bounded(
        15,
        2,
        1000,
        doc="Iterations per attempt before a restart from a random configuration (on the "
        "benchmark 90-95 % of the attempts that succeed need at most 15).",
    )
    close_error_m: float = bounded(
        0.01,
        0.0,
        1.0,
        doc="An attempt whose error sqrt(E) is below this (metres) when attempt_iterations "
        "run out may go on up to close_iterations (slow, near-singular convergence).",
    )
    close_iterations: int = bounded(
        60, 2, 10000, doc="Iteration cap of an attempt that is close to the target."
    )
    stall_window: int = bounded(
        3,
        1,
        100,
        doc="Restart early when E has not fallen below stall_ratio times its value "
        "this many iterations ago.",
    )
    stall_ratio: float = bounded(0.5, 0.0, 1.0, doc="See stall_window.")
    stall_floor_m: float = bounded(
        1e-3,
        0.0,
        1.0,
        doc="No early restart once sqrt(E) is below this (metres): near the target the "
        "convergence is fast or, at a singularity, slow but steady.",
    )
    restart_pool: int = bounded(
        4096,
        16,
        1_000_000,
        doc="Random configurations drawn once per solver, from which every solve takes its "
        "restarts.",
    )
    tracik_solve_type: str = bounded(
        "Speed",
        choices=("Speed", "Distance", "Manip1", "Manip2"),
        doc="TRAC-IK's solve type (tracik backend).",
    )


@dataclass(frozen=True)
class CollisionConfig(ConfigSection):
    """Collision checks with coal (gtsam_ip.robot.collision)."""

    self_margin_m: float = bounded(
        0.0,
        0.0,
        0.1,
        doc="Two links closer than this count as colliding (metres).",
    )
    obstacle_margin_m: float = bounded(
        0.0,
        0.0,
        0.5,
        doc="A link closer than this to an obstacle (table, point cloud) counts as colliding.",
    )
    cloud_resolution_m: float = bounded(
        0.01,
        1e-4,
        0.5,
        doc="Leaf size of the octree a point cloud becomes: each point occupies the leaf "
        "cube holding it (metres).",
    )


@dataclass(frozen=True)
class MotionConfig(ConfigSection):
    """Timing of arm motions (gtsam_ip.robot.trajectory): the URDF's velocity limits, scaled,
    and acceleration limits the URDF does not give."""

    velocity_scale: float = bounded(
        1.0,
        0.01,
        1.0,
        doc="Fraction of each joint's URDF velocity limit that joint moves may use.",
    )
    revolute_acceleration: float = bounded(
        1.5,
        0.01,
        100.0,
        doc="Acceleration limit of every revolute joint (rad/s^2); the URDF has none.",
    )
    prismatic_acceleration: float = bounded(
        0.5,
        0.001,
        100.0,
        doc="Acceleration limit of every prismatic joint (m/s^2): torso and fingers.",
    )
    tool_acceleration: float = bounded(
        0.25,
        0.001,
        10.0,
        doc="Acceleration of the tool point along Cartesian paths (descent, push line, "
        "retract), m/s^2; the joints' own limits may lower it.",
    )
    vertical_speed: float = bounded(
        0.15,
        0.001,
        2.0,
        doc="Tool speed of the vertical descent to the pre-push pose and of the retract (m/s).",
    )


@dataclass(frozen=True)
class PushConfig(ConfigSection):
    """The push primitive (gtsam_ip.robot.push; method.md, "Pushing"): direction, geometry of
    the hand's path, the checks that refuse or shorten a push."""

    sigma_rad: float = bounded(
        0.4,
        0.0,
        3.2,
        doc="Standard deviation of the executed push angle around the potential field's "
        "direction (rad): alpha ~ N(alpha_p, sigma^2), so that a clump is not pushed back "
        "and forth. Paper: sigma_p = 0.4 rad.",
    )
    angle_attempts: int = bounded(
        4,
        1,
        100,
        doc="Draws of the push angle for one planned push: a refused angle (no reachable, "
        "collision-free motion) is drawn again from the same distribution; 1 keeps the "
        "paper's single draw.",
    )
    boundary_weight: float = bounded(
        1.0,
        0.0,
        100.0,
        doc="Weight of the repulsion from the closest point of the support plane's boundary, "
        "relative to one segment centroid (each potential is weight / r).",
    )
    distance_m: float = bounded(
        0.1,
        0.005,
        1.0,
        doc="How far a planned push moves its target (m); the hand travels contact_gap_m "
        "more, from the pre-push pose to the contact.",
    )
    speed_mps: float = bounded(
        0.07,
        0.001,
        1.0,
        doc="Tool speed along the push line (m/s); lowered if a joint's velocity limit needs it.",
    )
    height_m: float = bounded(
        0.025,
        0.0,
        0.5,
        doc="Height of the tool point above the support plane during the push line (m).",
    )
    tool_offset_m: float = bounded(
        0.015,
        -0.2,
        0.2,
        doc="The tool point: this far along gripper_link's x axis (the approach direction) "
        "from its origin, between the closed finger pads (their ends are 0.025 m out).",
    )
    contact_gap_m: float = bounded(
        0.01,
        0.0,
        0.2,
        doc="Gap between the hand and the target at the pre-push pose (m), measured along the "
        "push direction on the hand's and the target's shapes.",
    )
    approach_clearance_m: float = bounded(
        0.05,
        0.0,
        1.0,
        doc="The hand comes to the pre-push pose from above: its lowest point this high "
        "above the tallest obstacle (m), then descends vertically.",
    )
    workspace_margin_m: float = bounded(
        0.05,
        0.0,
        1.0,
        doc="A push is shortened so that the target's footprint ends at least this far "
        "inside the support plane's boundary (m).",
    )
    min_distance_m: float = bounded(
        0.02,
        0.0,
        1.0,
        doc="A push shortened below this (m) is refused instead (reason 'workspace').",
    )
    line_step_m: float = bounded(
        0.01,
        0.001,
        0.1,
        doc="Spacing of the IK waypoints along Cartesian paths (m): each is solved from the "
        "previous one and collision-checked.",
    )
    max_joint_step_rad: float = bounded(
        0.3,
        0.01,
        3.0,
        doc="Largest joint change between consecutive Cartesian waypoints; more means the IK "
        "jumped to another branch and the orientation candidate is dropped.",
    )
    collision_margin_m: float = bounded(
        0.005,
        0.0,
        0.1,
        doc="Clearance every planned configuration keeps from the support plane and the "
        "objects (m).",
    )
    max_tilt_rad: float = bounded(
        0.7,
        0.0,
        1.2,
        doc="The hand points down; candidate orientations also tilt it by up to this from the "
        "vertical (rad), leaning the wrist back along the push or towards the robot.",
    )
    tilt_steps: int = bounded(
        2,
        0,
        10,
        doc="Number of tilted candidate angles (evenly spaced up to max_tilt_rad) besides the "
        "vertical one.",
    )
    transit_resolution_rad: float = bounded(
        0.05,
        0.001,
        1.0,
        doc="Joint moves between the rest pose and the path above the target are checked for "
        "collisions at this joint-space spacing (largest joint change per check).",
    )
    via_height_m: float = bounded(
        0.2,
        0.0,
        1.0,
        doc="When the joint move from the rest pose collides, it goes through a via pose this "
        "far above the pre-push pose (m).",
    )
    ik_time_budget_s: float = bounded(
        0.002,
        1e-4,
        10.0,
        doc="Time budget of each IK solve of the planner (IKConfig.time_budget_s for its "
        "solves): reachable waypoints solve in well under a millisecond (seeded from their "
        "neighbour), so the budget mostly bounds the cost of a refusal.",
    )
    ik_attempts: int = bounded(
        3,
        1,
        100,
        doc="IK solutions tried for the first pose of a candidate (from the rest pose, then "
        "random seeds) until one is collision-free.",
    )
    reach_prefilter: bool = bounded(
        True,
        doc="Before a waypoint's IK (the pre-push pose, the push line, the descent, the "
        "retract; a grasp's reach and lift), refuse it when the arm cannot reach it: its "
        "wrist-flex joint beyond the upper arm and forearm's length of the nearest place "
        "the shoulder pan can carry the shoulder (gtsam_ip.robot.push.ArmReach, a necessary "
        "condition read from the URDF), where the IK would fail after all its restarts. "
        "Off: every waypoint goes to the IK.",
    )
    hand_prefilter: bool = bounded(
        True,
        doc="Before any IK, refuse an orientation candidate whose hand, at the pre-push pose, "
        "would come within collision_margin_m of a point of an obstacle cloud (the "
        "gripper's pose alone places the hand, so no arm configuration avoids it); and "
        "when the pre-push pose's full check finds only the hand's links touching "
        "obstacles, do not try other IK solutions of it (ik_attempts). Off: both go to "
        "the IK and the full checks.",
    )
    reach_margin_m: float = bounded(
        0.005,
        0.0,
        0.5,
        doc="reach_prefilter refuses a waypoint only when its wrist is at least this far "
        "(m) beyond the arm's length: numerical slack for a bound that solved poses meet "
        "exactly at full stretch.",
    )


@dataclass(frozen=True)
class RobotConfig(ConfigSection):
    """Robot-side settings: inverse kinematics, collision checks, motion timing, pushing."""

    ik: IKConfig = field(default_factory=IKConfig)
    collision: CollisionConfig = field(default_factory=CollisionConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    push: PushConfig = field(default_factory=PushConfig)


#: The defaults, shared as default arguments (the sections are frozen).
DEFAULT_IK_CONFIG = IKConfig()
DEFAULT_COLLISION_CONFIG = CollisionConfig()
DEFAULT_MOTION_CONFIG = MotionConfig()
DEFAULT_PUSH_CONFIG = PushConfig()
DEFAULT_ROBOT_CONFIG = RobotConfig()
