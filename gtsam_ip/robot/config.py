"""Configuration of the robot's inverse kinematics and collision checks.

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
class RobotConfig(ConfigSection):
    """Robot-side settings: inverse kinematics and collision checks."""

    ik: IKConfig = field(default_factory=IKConfig)
    collision: CollisionConfig = field(default_factory=CollisionConfig)


#: The defaults, shared as default arguments (the sections are frozen).
DEFAULT_IK_CONFIG = IKConfig()
DEFAULT_COLLISION_CONFIG = CollisionConfig()
DEFAULT_ROBOT_CONFIG = RobotConfig()
