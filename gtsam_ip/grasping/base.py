"""The grasp-proposal interface: a cloud, the support and the gripper in, ranked grasp poses
with scores out. :class:`~gtsam_ip.grasping.antipodal.AntipodalGrasps` implements it with
geometry alone; a learned detector drops in beside it by implementing :class:`GraspDetector`.
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from gtsam_ip.grasping.gripper import GripperGeometry
from gtsam_ip.robot.push import SupportRect


@dataclass(frozen=True)
class GraspCandidate:
    """A grasp: the hand frame's pose ``T_base_hand`` (x the approach, y the closing
    direction; for the Fetch the pose of gripper_link) and its score (higher is better,
    1 at most). ``antipodal`` is the share of contact normals inside the friction cone on
    the weaker side, ``points`` the cloud points between the fingers, ``width`` their extent
    along the closing direction (what the fingers close on), ``sample`` the surface point
    (base frame) the candidate was built at."""

    T_base_hand: np.ndarray  # noqa: N815
    score: float
    antipodal: float
    points: int
    width: float
    sample: np.ndarray
    details: dict = field(default_factory=dict, compare=False)

    @property
    def approach(self) -> np.ndarray:
        return self.T_base_hand[:3, 0].copy()

    @property
    def closing(self) -> np.ndarray:
        return self.T_base_hand[:3, 1].copy()

    def summary(self) -> dict:
        """JSON-friendly: the pose's position and axes, the scores."""
        T = self.T_base_hand  # noqa: N806
        return {
            "position": [round(float(v), 5) for v in T[:3, 3]],
            "approach": [round(float(v), 4) for v in T[:3, 0]],
            "closing": [round(float(v), 4) for v in T[:3, 1]],
            "score": round(float(self.score), 4),
            "antipodal": round(float(self.antipodal), 4),
            "points": int(self.points),
            "width_m": round(float(self.width), 4),
        }


class GraspDetector(abc.ABC):
    """Proposes grasps on one object's cloud."""

    #: The name ``--grasp-detector`` and the outputs use.
    name = ""

    @abc.abstractmethod
    def propose(
        self,
        points_base: np.ndarray,
        support: SupportRect,
        gripper: GripperGeometry,
        obstacle_points: np.ndarray | None = None,
        seed: int = 0,
        accept: Callable[[GraspCandidate], bool] | None = None,
    ) -> list[GraspCandidate]:
        """Candidates on ``points_base`` (the object's cloud, base frame), best first: none
        whose hand meets the cloud, ``obstacle_points`` (other objects' clouds) or the
        support, and only those ``accept`` (when given: e.g. the arm's side) takes, tested
        before the ranking is cut to the most candidates returned, so that the cut keeps
        candidates the caller can use. Deterministic for a given ``seed``."""
