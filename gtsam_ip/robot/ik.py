"""Inverse kinematics of a chain's tip frame: position and orientation, within joint limits.

Two backends behind one interface (:class:`IKSolver`, made by :func:`make_ik` from
``IKConfig.backend``): ``pinocchio``, this module's solver, and ``tracik``, TRAC-IK through
pytracik (:mod:`gtsam_ip.robot.tracik`). Both return an :class:`IKResult`; a target they cannot
reach is not an exception, the result says why.

The pinocchio solver (:class:`PinocchioIK`), per iteration: one Pinocchio call gives the tip's
pose and Jacobian (``computeFrameJacobian`` in LOCAL_WORLD_ALIGNED also updates the frame's
placement); the error is the position difference and the rotation vector
``log3(R_target R^T)``, both in the root frame; the step is Levenberg-Marquardt with a damping
that follows the error (``lambda = damping * E + damping_floor``, Sugihara 2011), solved by
LAPACK's Cholesky ``dposv`` on the n x n normal equations. Joint limits by projection, with two
refinements that made the difference on the benchmark (robot/README.md has the figures):

- a revolute joint that would leave its range is moved by 2 pi instead when that lands inside
  (the same pose): the Fetch's roll joints ([-pi, pi]) and UR5's +-2 pi joints become
  effectively continuous, and Panda's joints can jump their forbidden gap;
- a joint at a limit that the step pushes further out is frozen and the step is solved again
  without it (an active set), instead of clamping a step computed with it.

An attempt is abandoned and restarted from a random configuration after ``attempt_iterations``
(up to ``close_iterations`` when it is already close), or early when its error has not halved
over ``stall_window`` iterations; restarts go on until the time budget is spent, or, with
``max_restarts`` set, until that many were made (a budget that does not depend on the
machine's speed: the closed loop uses it so that a seeded episode repeats exactly).

Failure reasons: ``unreachable`` (the target lies beyond the chain's reach: answered at once),
``joint_limits`` (the best attempt, freed of the limits, converges: solutions exist only outside
them), ``timeout`` (the budget ran out otherwise).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dposv

from gtsam_ip.errors import ConfigError
from gtsam_ip.robot.config import DEFAULT_IK_CONFIG, IKConfig
from gtsam_ip.robot.model import Chain

log = logging.getLogger(__name__)

IK_BACKENDS = ("pinocchio", "tracik")

UNREACHABLE = "unreachable"
TIMEOUT = "timeout"
JOINT_LIMITS = "joint_limits"

_TWO_PI = 2.0 * math.pi
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class IKResult:
    """One IK answer. ``q`` is the chain's configuration: the solution, or the best one found
    when not solved (the errors are those of ``q``). ``reason`` is empty when solved, else one
    of ``unreachable``, ``timeout``, ``joint_limits``; ``detail`` says more, for people."""

    solved: bool
    q: np.ndarray
    position_error_m: float
    rotation_error_rad: float
    iterations: int
    restarts: int
    time_s: float
    backend: str
    reason: str = ""
    detail: str = ""


class IKSolver:
    """Inverse kinematics of ``chain``'s tip frame; a backend implements :meth:`_search`.

    One solver per thread: it keeps Pinocchio data and a restart generator.
    """

    name = ""

    def __init__(self, chain: Chain, config: IKConfig = DEFAULT_IK_CONFIG):
        self.chain = chain
        self.config = config
        self._data = chain.model.createData()
        self._fid = chain.tip_frame_id
        self._lower = chain.lower.tolist()
        self._upper = chain.upper.tolist()
        self._revolute = chain.revolute.tolist()
        self._base_is_root = bool(np.array_equal(chain.T_root_base, np.eye(4)))

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.chain.joint_names

    def solve(self, T_base_tip: np.ndarray, q_seed: np.ndarray | None = None) -> IKResult:  # noqa: N803
        """Joint positions that put the tip at ``T_base_tip`` (4x4, in the chain's base frame),
        searched from ``q_seed`` first (the chain's configuration, brought into the limits like
        every step; default: a random configuration)."""
        t0 = time.perf_counter()
        chain = self.chain
        T = np.asarray(T_base_tip, dtype=np.float64)
        if T.shape != (4, 4) or not math.isfinite(T.sum()):
            raise ValueError(f"T_base_tip must be a finite 4x4 matrix, got {T!r}")
        seed = None
        if q_seed is not None:
            seed = np.asarray(q_seed, dtype=np.float64)
            if seed.shape != (chain.n,) or not math.isfinite(seed.sum()):
                raise ValueError(f"q_seed must be finite with shape ({chain.n},), got {seed!r}")
            seed = self._into_limits(seed.tolist(), seed.tolist())[0]
        d = T[:3, 3] - chain.reach_center_base
        distance = math.sqrt(d.dot(d))
        if not self._base_is_root:
            T = chain.T_root_base @ T
        p_target, R_target = T[:3, 3].copy(), T[:3, :3].copy()
        if distance > chain.reach_m:
            q = chain.reference[chain.indices].copy() if seed is None else seed
            detail = (
                f"the target is {distance:.3f} m from the chain's first joint, beyond its "
                f"reach of {chain.reach_m:.3f} m"
            )
            errors = self.pose_errors(q, p_target, R_target)
            return self._result(q, False, 0, 0, t0, errors, UNREACHABLE, detail)
        return self._search(p_target, R_target, seed, t0)

    def _search(self, p_target, R_target, seed, t0) -> IKResult:
        raise NotImplementedError

    def reset(self) -> None:
        """Back to the state just after construction: the same solves give the same answers
        as a new solver's (a planner reuses one solver per plan instead of building one)."""

    def pose_errors(self, q: np.ndarray, p_target: np.ndarray, R_target: np.ndarray):
        """Position and rotation error vectors (root frame) of ``q`` to the target."""
        pin.framesForwardKinematics(self.chain.model, self._data, q)
        M = self._data.oMf[self._fid]
        return p_target - M.translation, pin.log3(R_target @ M.rotation.T)

    def _within_tolerance(self, dp: np.ndarray, dr: np.ndarray) -> bool:
        return bool(
            np.abs(dp).max() <= self.config.position_tolerance_m
            and np.abs(dr).max() <= self.config.rotation_tolerance_rad
        )

    def _into_limits(self, q_new: list, q_old: list) -> tuple[np.ndarray, list[int] | None]:
        """``q_new`` brought into the limits, and the joints that were already at a limit in
        ``q_old`` and are pushed further out (None when there are none).

        A revolute joint outside its range is moved by 2 pi when that lands inside (the same
        pose); any other value outside is clamped. Plain Python: for the 6-8 joints of an arm
        it is faster than the numpy equivalent, and it runs at every iteration.
        """
        blocked = None
        for i, v in enumerate(q_new):
            lo = self._lower[i]
            hi = self._upper[i]
            if lo <= v <= hi:
                continue
            if self._revolute[i]:
                w = lo + (v - lo) % _TWO_PI
                if w <= hi:
                    q_new[i] = w
                    continue
            if not lo < q_old[i] < hi:
                if blocked is None:
                    blocked = []
                blocked.append(i)
            q_new[i] = lo if v < lo else hi
        return np.array(q_new), blocked

    def _result(self, q, solved, iterations, restarts, t0, errors, reason="", detail=""):
        dp, dr = errors
        return IKResult(
            solved=solved,
            q=q,
            position_error_m=math.sqrt(dp.dot(dp)),
            rotation_error_rad=math.sqrt(dr.dot(dr)),
            iterations=iterations,
            restarts=restarts,
            time_s=time.perf_counter() - t0,
            backend=self.name,
            reason=reason,
            detail=detail,
        )


class PinocchioIK(IKSolver):
    """The project's solver (module docstring): damped Newton steps on Pinocchio's kinematics,
    joint limits by periodic projection and an active set, restarts within a time budget.

    Restarts come from a pool of configurations drawn uniformly within the limits by a
    Generator seeded with ``config.seed``; each solve starts at a pool offset drawn from a
    second seeded stream (one draw per solve), so a solve's restarts do not depend on how many
    earlier solves needed.
    """

    name = "pinocchio"

    def __init__(self, chain: Chain, config: IKConfig = DEFAULT_IK_CONFIG):
        super().__init__(chain, config)
        rng = np.random.default_rng(config.seed)
        self._pool = rng.uniform(chain.lower, chain.upper, size=(config.restart_pool, chain.n))
        self._offsets: list[int] = []
        self.reset()
        self._weights = np.array([1.0, 1.0, 1.0] + [config.rotation_weight_m] * 3)

    def reset(self) -> None:
        self._offset_rng = np.random.default_rng([self.config.seed, 1])
        self._offsets = []

    def _next_offset(self) -> int:
        if not self._offsets:
            self._offsets = self._offset_rng.integers(len(self._pool), size=1024).tolist()[::-1]
        return self._offsets.pop()

    def _search(self, p_target, R_target, seed, t0) -> IKResult:
        cfg = self.config
        model, data, fid = self.chain.model, self._data, self._fid
        n = self.chain.n
        pool, n_pool = self._pool, len(self._pool)
        offset = self._next_offset()
        deadline = t0 + cfg.time_budget_s
        tol_p, tol_r = cfg.position_tolerance_m, cfg.rotation_tolerance_rad
        gate_p, gate_r = 3.0 * tol_p * tol_p, 3.0 * tol_r * tol_r  # norms before coordinates
        w2 = cfg.rotation_weight_m**2
        W = self._weights
        c, floor = cfg.damping, cfg.damping_floor
        max_k = cfg.attempt_iterations
        close_k = max(cfg.close_iterations, max_k)
        close_E = cfg.close_error_m**2
        window, ratio, stall_E = cfg.stall_window, cfg.stall_ratio, cfg.stall_floor_m**2
        history = [0.0] * (close_k + 1)
        diag = slice(None, None, n + 1)
        e = np.empty(6)
        cfj, log3, oMf, into_limits = (
            pin.computeFrameJacobian,
            pin.log3,
            data.oMf,
            self._into_limits,
        )

        q = pool[offset].copy() if seed is None else seed.copy()
        iterations = restarts = k = 0
        best_E, best_q = math.inf, q
        while True:
            J = cfj(model, data, q, fid, _LWA)
            M = oMf[fid]
            dp = p_target - M.translation
            dr = log3(R_target @ M.rotation.T)
            ep = dp.dot(dp)
            er = dr.dot(dr)
            iterations += 1
            if ep <= gate_p and er <= gate_r and self._within_tolerance(dp, dr):
                return self._result(q, True, iterations, restarts, t0, (dp, dr))
            E = ep + w2 * er
            history[k] = E
            k += 1
            if (k >= max_k and (E > close_E or k >= close_k)) or (
                k > window and E > stall_E and E > ratio * history[k - 1 - window]
            ):
                if E < best_E:
                    best_E, best_q = E, q
                if cfg.max_restarts:
                    if restarts >= cfg.max_restarts:
                        break
                elif time.perf_counter() > deadline:
                    break
                restarts += 1
                q = pool[(offset + restarts) % n_pool].copy()
                k = 0
                continue
            e[:3] = dp
            e[3:] = dr
            JW = J.T * W
            A = JW.dot(J)
            A.reshape(-1)[diag] += c * E + floor
            g = JW.dot(e)
            q_old = q.tolist()
            q, blocked = into_limits((q + dposv(A, g)[1]).tolist(), q_old)
            if blocked is not None:
                # Freeze the joints pushed against their limits and solve for the others.
                A[blocked, :] = 0.0
                A[:, blocked] = 0.0
                A[blocked, blocked] = 1.0
                g[blocked] = 0.0
                q = into_limits((np.array(q_old) + dposv(A, g)[1]).tolist(), q_old)[0]
        return self._failure(best_q, p_target, R_target, iterations, restarts, t0)

    def _failure(self, q, p_target, R_target, iterations, restarts, t0) -> IKResult:
        errors = self.pose_errors(q, p_target, R_target)
        dp, dr = errors
        detail = (
            f"best attempt {math.sqrt(dp.dot(dp)) * 1e3:.2f} mm and {math.sqrt(dr.dot(dr)):.4f} "
            f"rad from the target after {restarts} restarts ({iterations} iterations)"
        )
        reason = TIMEOUT
        if self._converges_without_limits(q, p_target, R_target):
            reason = JOINT_LIMITS
            detail += "; without joint limits it converges"
        log.debug("IK not solved (%s): %s", reason, detail)
        return self._result(q, False, iterations, restarts, t0, errors, reason, detail)

    def _converges_without_limits(self, q, p_target, R_target, iterations: int = 40) -> bool:
        """Whether plain damped Newton from ``q`` with the limits ignored reaches the target."""
        cfg = self.config
        model, data, fid = self.chain.model, self._data, self._fid
        eye = np.eye(self.chain.n)
        for _ in range(iterations):
            J = pin.computeFrameJacobian(model, data, q, fid, _LWA)
            M = data.oMf[fid]
            dp = p_target - M.translation
            dr = pin.log3(R_target @ M.rotation.T)
            if self._within_tolerance(dp, dr):
                return True
            E = dp.dot(dp) + cfg.rotation_weight_m**2 * dr.dot(dr)
            JW = J.T * self._weights
            A = JW.dot(J) + (cfg.damping * E + cfg.damping_floor) * eye
            q = q + dposv(A, JW.dot(np.concatenate([dp, dr])))[1]
        return False


def make_ik(
    chain: Chain, config: IKConfig = DEFAULT_IK_CONFIG, backend: str | None = None
) -> IKSolver:
    """The solver named by ``backend`` (default ``config.backend``) for ``chain``."""
    name = config.backend if backend is None else backend
    if name == "pinocchio":
        return PinocchioIK(chain, config)
    if name == "tracik":
        from gtsam_ip.robot.tracik import TracIKSolver

        return TracIKSolver(chain, config)
    raise ConfigError(f"IK backend {name!r} is not one of {list(IK_BACKENDS)}")
