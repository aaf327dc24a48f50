"""Forward kinematics and frame Jacobians of a robot model (Pinocchio, no pybullet).

Every pose is ``T_base_<frame>``: the frame in the model's root frame (``base_link`` for the
Fetch). Jacobians map joint velocities to the frame's spatial velocity ``[v; omega]``
(linear first) expressed in the chosen reference:

- ``"world_aligned"`` (default): the velocity of the frame's origin and its angular velocity,
  both in base-frame axes (Pinocchio's LOCAL_WORLD_ALIGNED);
- ``"local"``: the same twist in the frame's own axes (LOCAL);
- ``"world"``: the spatial twist at the base origin (WORLD).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from gtsam_ip.errors import ConfigError
from gtsam_ip.robot.model import RobotModel

_REFERENCES = {
    "world_aligned": pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
    "local": pin.ReferenceFrame.LOCAL,
    "world": pin.ReferenceFrame.WORLD,
}


class Kinematics:
    """Forward kinematics of any frame of ``robot``; holds its own Pinocchio data (one per
    thread)."""

    def __init__(self, robot: RobotModel):
        self.robot = robot
        self._data = robot.model.createData()

    def T_base_frame(self, q: np.ndarray, frame: str) -> np.ndarray:  # noqa: N802
        """The 4x4 pose of ``frame`` at configuration ``q``."""
        fid = self.robot.frame_id(frame)
        q = self.robot.check(q)
        pin.forwardKinematics(self.robot.model, self._data, q)
        return pin.updateFramePlacement(self.robot.model, self._data, fid).homogeneous.copy()

    def frame_poses(self, q: np.ndarray, frames: tuple[str, ...] | None = None) -> dict:
        """``{frame: T_base_frame}`` for ``frames`` (default: every link)."""
        frames = self.robot.link_names if frames is None else frames
        ids = [self.robot.frame_id(f) for f in frames]
        pin.framesForwardKinematics(self.robot.model, self._data, self.robot.check(q))
        return {f: self._data.oMf[i].homogeneous.copy() for f, i in zip(frames, ids, strict=True)}

    def link_transforms(self, q: np.ndarray) -> list[tuple[str, str, np.ndarray, bool]]:
        """Every URDF joint's ``(parent link, child link, T_parent_child, fixed)`` at ``q``:
        the transforms a robot's state publisher sends (moving joints on /tf, fixed ones on
        /tf_static)."""
        poses = self.frame_poses(q)
        out = []
        for _, kind, parent, child in self.robot.link_tree:
            if parent in poses and child in poses:
                T = np.linalg.inv(poses[parent]) @ poses[child]  # noqa: N806
                out.append((parent, child, T, kind == "fixed"))
        return out

    def frame_jacobian(
        self, q: np.ndarray, frame: str, reference: str = "world_aligned"
    ) -> np.ndarray:
        """The (6, n) Jacobian of ``frame``: rows ``[v; omega]``, columns the model's joints."""
        if reference not in _REFERENCES:
            raise ConfigError(f"reference = {reference!r} is not one of {sorted(_REFERENCES)}")
        fid = self.robot.frame_id(frame)
        q = self.robot.check(q)
        return pin.computeFrameJacobian(
            self.robot.model, self._data, q, fid, _REFERENCES[reference]
        ).copy()
