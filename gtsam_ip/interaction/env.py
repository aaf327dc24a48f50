"""The simulated tabletop behind a narrow contract, as an agent sees it.

:class:`TabletopEnv` wraps a :class:`~gtsam_ip.sim.world.World` with the Fetch: ``reset()``
renders the first view, ``push(plan)`` and ``grasp(plan)`` act and render the next view with
the arm tucked out of sight. What they return (:class:`Observation`) is what a robot has:
the RGB-D frame, its measured joint positions and the head camera's pose in its base frame
by forward kinematics of those joints (``T_base_cam``). Ground truth is a separate door,
the frames' ``ground_truth`` and :meth:`TabletopEnv.truth_objects`, used by the episode's
scorer and the recording only: with ``record_truth=False`` the environment reads no ground
truth. One simulator query stays, as the physical act of a grasp and not a perception:
after the hold, what touches both fingers is carried off the table (when the fingers sense
something but no object touches both, nothing is carried off, and the robot still takes its
map as grasped).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from gtsam_ip.errors import SceneError
from gtsam_ip.robot.kinematics import Kinematics
from gtsam_ip.robot.model import FETCH_CAMERA_FRAME
from gtsam_ip.sim.scene import Scene
from gtsam_ip.types import RGBDFrame


@dataclass
class Observation:
    """What the robot perceives after an action."""

    frame: RGBDFrame
    joint_positions: dict[str, float]
    T_base_cam: np.ndarray  # noqa: N815 - head camera (optical) in base_link, from the joints


@dataclass
class GraspOutcome:
    """What a grasp did, as the robot senses it: ``completed`` (the plan ran), ``holding``
    (the closed fingers stopped on something), the fingers' gap; and, when the environment
    records the truth, what the scorer needs: ``held`` the objects between the fingers after
    the hold and ``rise_m`` how far each rose."""

    completed: bool
    holding: bool
    finger_gap_m: float
    duration_s: float
    held: list[str] = dataclasses.field(default_factory=list)
    rise_m: dict[str, float] = dataclasses.field(default_factory=dict)


def closed_loop_scene(scene: Scene) -> Scene:
    """``scene`` for the closed loop: its scripted pushes dropped, the Fetch's arm as the
    pusher. SceneError when the scene has no ``robot:`` (no Fetch to act)."""
    if scene.robot is None:
        raise SceneError(
            scene.label,
            "the closed loop needs the Fetch: the scene has no 'robot:' key (see docs/scenes.md)",
        )
    if scene.camera_trajectory is not None:
        raise SceneError(
            scene.label, "the closed loop needs a fixed head camera, not a camera trajectory"
        )
    return dataclasses.replace(scene, pusher="arm", pushes=())


class TabletopEnv:
    """The environment of the closed loop (module docstring)."""

    def __init__(
        self,
        scene: Scene,
        *,
        seed: int = 0,
        renderer: str = "auto",
        noise=None,
        world_config=None,
        robot_config=None,
        record_truth: bool = True,
    ):
        from gtsam_ip.sim.noise import NoiseConfig
        from gtsam_ip.sim.world import World

        self.scene = closed_loop_scene(scene)
        self.record_truth = bool(record_truth)
        self.world = World(
            self.scene,
            renderer=renderer,
            seed=seed,
            noise=NoiseConfig() if noise is None else noise,
            config=world_config,
            robot_config=robot_config,
        )
        self.arm = self.world.actuator
        self.robot = self.arm.robot
        self.q_rest = self.arm.q_rest.copy()
        self._kinematics = Kinematics(self.robot)
        self._index = 0
        self._t0 = self.world.sim_time_s

    # ------------------------------------------------------------------ the robot's side
    @property
    def renderer(self) -> str:
        return self.world.renderer

    def observe(self) -> Observation:
        """Render the head camera's view now (the next frame index)."""
        w = self.world
        frame = w.render(
            index=self._index,
            timestamp_ns=round((w.sim_time_s - self._t0) * 1e9),
            ground_truth=self.record_truth,
        )
        self._index += 1
        joints = w.joint_positions()
        q = np.array([joints[n] for n in self.robot.joint_names])
        T_base_cam = self._kinematics.T_base_frame(q, FETCH_CAMERA_FRAME)  # noqa: N806
        frame.T_base_cam = T_base_cam  # the static map's prior (the robot's head pose)
        return Observation(frame, joints, T_base_cam)

    def reset(self) -> Observation:
        """The first view (the scene settled, the arm tucked)."""
        return self.observe()

    def measured_q(self) -> np.ndarray:
        return self.arm.q()

    def push(self, plan) -> tuple[object, Observation]:
        """Execute a planned push (the arm returns to its tuck; the scene settles), then
        observe."""
        result = self.world.push(plan)
        return result, self.observe()

    def grasp(
        self, plan, hold_s: float, put_back: bool = False
    ) -> tuple[GraspOutcome, Observation]:
        """Execute a planned grasp and hold; then either set the held object aside out of
        view (what the robot does with what it grasped, when the fingers hold something and
        ``put_back`` is False) or put it back down where it was taken (``put_back``, or when
        nothing is held), back out, tuck, observe."""
        w = self.world
        z_before = {n: T[2, 3] for n, T in w.object_poses().items()} if self.record_truth else {}
        result = w.execute_grasp(plan, hold_s)
        outcome = GraspOutcome(result.completed, result.holding, result.finger_gap_m, 0.0)
        if self.record_truth:
            outcome.held = w.objects_between_fingers()
            outcome.rise_m = {n: float(w.object_pose(n)[2, 3] - z_before[n]) for n in outcome.held}
        if result.holding and not put_back:
            w.take_away_held()  # the physical act of carrying it off, not a perception
        w.undo_grasp(plan)
        w.tuck()
        w.settle()
        outcome.duration_s = result.duration_s
        return outcome, self.observe()

    # --------------------------------------------------------------- ground truth (scorer)
    def truth_objects(self):
        """Scoring: the objects' ground-truth records (index, name, shape, mesh)."""
        return self.world.objects()

    def truth_fallen(self) -> list[str]:
        """Scoring: the objects that fell off the table so far."""
        return sorted(self.world.fallen_objects)

    def close(self) -> None:
        self.world.close()

    def __enter__(self) -> TabletopEnv:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
