"""The TRAC-IK backend: TRAC-IK (KDL Newton and an SQP solver racing, restarts until a
timeout) through pytracik, behind :class:`gtsam_ip.robot.ik.IKSolver`.

pytracik reads the URDF from a file: it gets the model's rewritten text (continuous joints
bounded to [-pi, pi], no ``<safety_controller>`` tags, which make TRAC-IK read every limit as
~0), so both backends solve the same problem. Its call wants float64 ndarrays.

Its limits are float32: an answer may sit ~1e-7 outside a limit, so it is clamped. Its epsilon
bounds each coordinate of its error twist, but not in the root frame: answers came back with
coordinates up to 1.35e-5 for an epsilon of 1e-5 (norms up to 1.6e-5). So an answer counts as
solved when the norms of its position and rotation errors are within sqrt(3) times the
tolerances, what a per-coordinate bound in any frame implies (the pinocchio backend is held to
the per-coordinate bound in the root frame, which is stricter). TRAC-IK gives no reason for a
failure: past the reach test it is reported as ``timeout``.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from gtsam_ip.errors import ConfigError
from gtsam_ip.robot.config import DEFAULT_IK_CONFIG, IKConfig
from gtsam_ip.robot.ik import TIMEOUT, IKResult, IKSolver
from gtsam_ip.robot.model import Chain

_SQRT3 = math.sqrt(3.0)
INSTALL_HINT = "the tracik IK backend needs pytracik: pip install 'pytracik>=0.0.3,<0.1'"


@contextlib.contextmanager
def _quiet_fds() -> Iterator[None]:
    """Silence file descriptors 1 and 2: KDL's URDF parser prints warnings (a root link with
    an inertia) with printf, which nothing else can turn off."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


class TracIKSolver(IKSolver):
    """TRAC-IK on the same chain, with ``config.time_budget_s`` as its timeout, the smaller
    tolerance as its epsilon and ``config.tracik_solve_type``."""

    name = "tracik"

    def __init__(self, chain: Chain, config: IKConfig = DEFAULT_IK_CONFIG):
        super().__init__(chain, config)
        try:
            from trac_ik import TracIK
        except ImportError:
            raise ConfigError(INSTALL_HINT) from None
        epsilon = min(config.position_tolerance_m, config.rotation_tolerance_rad)
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / (chain.robot.urdf_path.stem + ".urdf")
            path.write_text(chain.robot.urdf_xml)
            with _quiet_fds():
                self._ik = TracIK(
                    chain.base_frame,
                    chain.tip_frame,
                    str(path),
                    timeout=config.time_budget_s,
                    epsilon=epsilon,
                    solver_type=config.tracik_solve_type,
                )
        if self._ik.dof != chain.n:
            raise ConfigError(
                f"TRAC-IK found {self._ik.dof} joints from {chain.base_frame} to "
                f"{chain.tip_frame}, the chain has {chain.n}"
            )
        self._T_base_root = np.linalg.inv(chain.T_root_base)

    def _search(self, p_target, R_target, seed, t0) -> IKResult:
        chain = self.chain
        if seed is None:
            seed = chain.reference[chain.indices].copy()
        p_base, R_base = p_target, R_target
        if not self._base_is_root:  # TRAC-IK works in the chain's base frame
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = R_target, p_target
            T = self._T_base_root @ T
            p_base, R_base = T[:3, 3].copy(), T[:3, :3].copy()
        q = self._ik.ik(p_base, R_base, np.ascontiguousarray(seed, dtype=np.float64))
        if q is None:
            errors = self.pose_errors(seed, p_target, R_target)
            detail = f"TRAC-IK found no solution within {self.config.time_budget_s * 1e3:.1f} ms"
            return self._result(seed, False, 0, 0, t0, errors, TIMEOUT, detail)
        q = np.clip(np.asarray(q, dtype=np.float64), chain.lower, chain.upper)
        errors = self.pose_errors(q, p_target, R_target)
        dp, dr = errors
        if (
            np.linalg.norm(dp) <= _SQRT3 * self.config.position_tolerance_m
            and np.linalg.norm(dr) <= _SQRT3 * self.config.rotation_tolerance_rad
        ):
            return self._result(q, True, 0, 0, t0, errors)
        detail = "TRAC-IK's answer is outside the tolerances"
        return self._result(q, False, 0, 0, t0, errors, TIMEOUT, detail)
