"""Point-plane RANSAC over 3D-3D point matches and candidate plane pairs.

Hypotheses come from the four minimal sets of :mod:`solvers`, mixed by what is
available: mostly 3-point sets, a ``plane_hypothesis_fraction`` of 2-point + 1-plane
and 1-point + 2-plane sets, and every 3-plane set enumerated (few planes). Cheap
rigid invariants (point distances, point-plane distances, normal angles, handedness)
reject inconsistent minimal sets before solving. A hypothesis scores its point
inliers plus ``plane_score_weight`` per frame plane with an inlier map plane.

Point inlier threshold (config ``point_inlier_model``): ``quadratic`` (default)
``max(point_inlier_min_m, point_inlier_m * z^2)`` with z the measurement's depth,
following the quadratic growth of RGB-D depth noise; ``fixed``: ``point_inlier_m``.

The iteration count adapts to the best hypothesis so far: with point inlier ratio w and
plane-pair inlier ratio q, one random draw is all-inlier with probability
``p = sum_kind share_kind * w^points(kind) * q^planes(kind)``, and drawing stops after
``log(1 - confidence) / log(1 - p)`` hypotheses (at most ``max_iterations``). The best
hypothesis is refined by least squares on its inliers, inliers re-evaluated, for
``refine_rounds`` rounds; the final sets keep one measurement per landmark (smallest
residual) and one-to-one plane pairs.
"""

from __future__ import annotations

import itertools
import logging
from collections import Counter
from dataclasses import dataclass, field
from math import comb, perm
from typing import Any

import numpy as np

from gtsam_ip.depth_model import axial_sigma_m
from gtsam_ip.registration import solvers
from gtsam_ip.registration.config import DEFAULT_CONFIG, RegistrationConfig
from gtsam_ip.registration.types import MotionGate, PosePrior

log = logging.getLogger(__name__)

#: Minimal-set kinds: (number of points, number of planes).
KINDS = {"3p": (3, 0), "2p1pl": (2, 1), "1p2pl": (1, 2), "3pl": (0, 3)}


@dataclass
class Correspondences:
    """Candidate correspondences; point arrays share their first axis M."""

    p_cam: np.ndarray  # (M, 3) measured points, camera frame
    p_map: np.ndarray  # (M, 3) matched landmark positions, map frame
    landmark: np.ndarray  # (M,) int64 landmark row of each match (for uniqueness)
    planes_cam: np.ndarray  # (F, 4) frame planes, camera frame
    planes_map: np.ndarray  # (P, 4) map planes, map frame; every (f, p) pair is a candidate
    #: Focal length (pixels) of the frame, for the 'ray' refinement model; None falls back
    #: to the isotropic model.
    focal_px: float | None = None

    @property
    def num_points(self) -> int:
        return int(self.p_cam.shape[0])


@dataclass
class RansacResult:
    """Best pose and its inliers; indices refer to the :class:`Correspondences` arrays."""

    success: bool
    reason: str | None
    T_map_cam: np.ndarray
    point_inliers: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    point_residuals: np.ndarray = field(default_factory=lambda: np.zeros(0))
    plane_inliers: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    diagnostics: dict[str, Any] = field(default_factory=dict)


def point_thresholds(p_cam: np.ndarray, config: RegistrationConfig) -> np.ndarray:
    """Per-measurement point inlier thresholds (metres) from the depth z of ``p_cam``."""
    if config.point_inlier_model == "fixed":
        return np.full(len(p_cam), config.point_inlier_m)
    z = np.abs(np.asarray(p_cam, dtype=float)[:, 2])
    return np.maximum(config.point_inlier_min_m, config.point_inlier_m * z**2)


class _Problem:
    """Correspondences with the arrays the sampling and scoring loops reuse."""

    def __init__(self, corr: Correspondences, config: RegistrationConfig):
        self.corr, self.cfg = corr, config
        self.M = corr.num_points
        self.thr = point_thresholds(corr.p_cam, config)
        F, P = len(corr.planes_cam), len(corr.planes_map)
        f, p = np.meshgrid(np.arange(F), np.arange(P), indexing="ij")
        f, p = f.ravel(), p.ravel()
        s = np.ones(len(f))
        if config.plane_sign_agnostic:
            f, p, s = np.r_[f, f], np.r_[p, p], np.r_[s, -s]
        # Candidate plane pairs; the map side already carries the sign it is matched with.
        self.pair_f, self.pair_p = f.astype(np.int64), p.astype(np.int64)
        self.pair_cam = corr.planes_cam.reshape(-1, 4)[self.pair_f]
        self.pair_map = corr.planes_map.reshape(-1, 4)[self.pair_p] * s[:, None]
        self.F, self.P = F, P
        self.cos_angle = np.cos(np.radians(config.plane_angle_deg))

    # --- scoring
    def point_residuals(self, T: np.ndarray) -> np.ndarray:
        """(B, M) distances |R p_cam + t - p_map| for poses (B, 4, 4)."""
        q = np.einsum("bij,mj->bmi", T[:, :3, :3], self.corr.p_cam) + T[:, None, :3, 3]
        return np.linalg.norm(q - self.corr.p_map[None], axis=-1)

    def plane_match(self, T: np.ndarray):
        """(B, F, P) plane inlier mask, normalised residual and the sign of the map plane."""
        B = T.shape[0]
        if self.F == 0 or self.P == 0:
            z = np.zeros((B, self.F, self.P))
            return z.astype(bool), z, z
        n_t = np.einsum("bij,fj->bfi", T[:, :3, :3], self.corr.planes_cam[:, :3])
        d_t = self.corr.planes_cam[None, :, 3] - np.einsum("bfi,bi->bf", n_t, T[:, :3, 3])
        cos = np.einsum("bfi,pi->bfp", n_t, self.corr.planes_map[:, :3])
        sign = np.where(cos < 0, -1.0, 1.0) if self.cfg.plane_sign_agnostic else np.ones_like(cos)
        cos = cos * sign
        off = np.abs(d_t[:, :, None] - sign * self.corr.planes_map[None, None, :, 3])
        inlier = (cos >= self.cos_angle) & (off < self.cfg.plane_offset_m)
        angle = np.arccos(np.clip(cos, -1.0, 1.0))
        resid = (angle / np.radians(self.cfg.plane_angle_deg)) ** 2 + (
            off / self.cfg.plane_offset_m
        ) ** 2
        return inlier, resid, sign

    def score(self, T: np.ndarray):
        """Scores, truncated costs (tie-break), point and plane inlier counts of (B,) poses."""
        res = self.point_residuals(T) if self.M else np.zeros((T.shape[0], 0))
        inl = res < self.thr
        n_pts = inl.sum(axis=1)
        cost = np.minimum((res / self.thr) ** 2, 1.0).sum(axis=1)
        pl_inl, pl_resid, _ = self.plane_match(T)
        n_pl = pl_inl.any(axis=2).sum(axis=1)
        if self.F and self.P:
            # Planes join the tie-break so that the better-fitting of equal-score plane
            # assignments wins (three planes alone fit exactly under several assignments).
            best_pl = np.where(pl_inl, pl_resid, 1.0).min(axis=2)
            cost = cost + self.cfg.plane_score_weight * np.minimum(best_pl, 1.0).sum(axis=1)
        return n_pts + self.cfg.plane_score_weight * n_pl, cost, n_pts, n_pl

    # --- hypotheses
    def solve(self, kind: str, pts: np.ndarray, pls: np.ndarray):
        """Poses (n, 4, 4), validity and solver validity (non-degenerate) for sampled point
        indices (n, a) and plane-pair indices (n, b)."""
        cfg = self.cfg
        pc, pm, thr = self.corr.p_cam[pts], self.corr.p_map[pts], self.thr[pts]
        qc, qm = self.pair_cam[pls], self.pair_map[pls]
        ok = self._consistent(pc, pm, thr, qc, qm)
        for i, j in itertools.combinations(range(pls.shape[1]), 2):  # one-to-one plane pairs
            ok &= self.pair_f[pls[:, i]] != self.pair_f[pls[:, j]]
            ok &= self.pair_p[pls[:, i]] != self.pair_p[pls[:, j]]
        if kind == "3p":
            T, ok_s = solvers.solve_3points_batch(pc, pm, cfg.min_point_separation_m)
        elif kind == "2p1pl":
            T, ok_s = solvers.solve_2points_1plane_batch(
                pc, pm, qc[:, 0], qm[:, 0], cfg.min_point_separation_m, cfg.min_direction_angle_deg
            )
        elif kind == "1p2pl":
            T, ok_s = solvers.solve_1point_2planes_batch(
                pc[:, 0], pm[:, 0], qc, qm, cfg.min_direction_angle_deg
            )
        else:
            T, ok_s = solvers.solve_3planes_batch(qc, qm, cfg.min_direction_angle_deg)
        return T, ok & ok_s, ok_s

    def _consistent(self, pc, pm, thr, qc, qm) -> np.ndarray:
        """Rigid invariants of a minimal set hold within the inlier thresholds."""
        cfg = self.cfg
        ok = np.ones(pc.shape[0], dtype=bool)
        for i, j in itertools.combinations(range(pc.shape[1]), 2):
            d_c = np.linalg.norm(pc[:, i] - pc[:, j], axis=-1)
            d_m = np.linalg.norm(pm[:, i] - pm[:, j], axis=-1)
            ok &= np.abs(d_c - d_m) <= thr[:, i] + thr[:, j]
        for i in range(pc.shape[1]):
            for k in range(qc.shape[1]):
                s_c = (qc[:, k, :3] * pc[:, i]).sum(-1) + qc[:, k, 3]
                s_m = (qm[:, k, :3] * pm[:, i]).sum(-1) + qm[:, k, 3]
                ok &= np.abs(s_c - s_m) <= thr[:, i] + cfg.plane_offset_m
        tol = 2 * np.radians(cfg.plane_angle_deg)
        for k, m in itertools.combinations(range(qc.shape[1]), 2):
            a_c = np.arccos(np.clip((qc[:, k, :3] * qc[:, m, :3]).sum(-1), -1, 1))
            a_m = np.arccos(np.clip((qm[:, k, :3] * qm[:, m, :3]).sum(-1), -1, 1))
            ok &= np.abs(a_c - a_m) <= tol
        if qc.shape[1] == 3:  # a rotation keeps the handedness of three normals
            ok &= np.sign(np.linalg.det(qc[..., :3])) == np.sign(np.linalg.det(qm[..., :3]))
        return ok

    def available_kinds(self) -> list[str]:
        n_pairs = len(self.pair_f)
        out = []
        if self.M >= 3:
            out.append("3p")
        if self.M >= 2 and n_pairs >= 1:
            out.append("2p1pl")
        if self.M >= 1 and self.F >= 2 and self.P >= 2:
            out.append("1p2pl")
        if self.F >= 3 and self.P >= 3:
            out.append("3pl")
        return out

    def plane_triples(self, cap: int, rng: np.random.Generator) -> np.ndarray:
        """3-plane minimal sets as (n, 3) pair indices (one-to-one, any sign): all of them,
        or ``cap`` random ones when there are more."""
        signs = len(self.pair_f) // max(self.F * self.P, 1)
        count = comb(self.F, 3) * perm(self.P, 3) * signs**3
        if count > cap:
            # Pair index c = (s * F + f) * P + p, following the layout built in __init__.
            f = np.argsort(rng.random((cap, self.F)), axis=1)[:, :3]
            p = np.argsort(rng.random((cap, self.P)), axis=1)[:, :3]
            s = rng.integers(0, signs, (cap, 3))
            return (s * self.F + f) * self.P + p
        index: dict[tuple[int, int], list[int]] = {}
        for c, (f, p) in enumerate(zip(self.pair_f, self.pair_p, strict=True)):
            index.setdefault((int(f), int(p)), []).append(c)
        out = []
        for fs in itertools.combinations(range(self.F), 3):
            for ps in itertools.permutations(range(self.P), 3):
                choices = [index[(f, p)] for f, p in zip(fs, ps, strict=True)]
                out.extend(itertools.product(*choices))
        return np.array(out, dtype=np.int64).reshape(-1, 3)

    # --- final sets
    def inlier_sets(self, T: np.ndarray):
        """Unique point inliers (index, residual) and one-to-one plane pairs (f, p, sign)."""
        res = self.point_residuals(T[None])[0] if self.M else np.zeros(0)
        idx = np.flatnonzero(res < self.thr)
        # One landmark, one measurement: keep the smallest residual.
        order = np.lexsort((res[idx], self.corr.landmark[idx]))
        idx = idx[order]
        lm = self.corr.landmark[idx]
        first = np.r_[True, lm[1:] != lm[:-1]] if len(idx) else np.zeros(0, bool)
        idx = np.sort(idx[first])
        inl, resid, sign = (a[0] for a in self.plane_match(T[None]))
        pairs = []
        used_f, used_p = set(), set()
        for f, p in sorted(zip(*np.nonzero(inl), strict=True), key=lambda fp: resid[fp]):
            if f not in used_f and p not in used_p:
                used_f.add(f)
                used_p.add(p)
                pairs.append((int(f), int(p), float(sign[f, p])))
        return idx, res[idx], pairs

    def refine(self, T: np.ndarray, idx: np.ndarray, pairs: list) -> np.ndarray | None:
        f = np.array([p[0] for p in pairs], dtype=np.int64)
        p = np.array([p[1] for p in pairs], dtype=np.int64)
        s = np.array([p[2] for p in pairs], dtype=float)
        return refine_on_inliers(
            T,
            self.corr.p_cam[idx],
            self.corr.p_map[idx],
            self.corr.planes_cam.reshape(-1, 4)[f],
            self.corr.planes_map.reshape(-1, 4)[p] * s[:, None],
            self.cfg,
            self.corr.focal_px,
        )


def refine_on_inliers(
    T_map_cam: np.ndarray,
    p_cam: np.ndarray,
    p_map: np.ndarray,
    planes_cam: np.ndarray,
    planes_map: np.ndarray,
    config: RegistrationConfig,
    focal_px: float | None,
) -> np.ndarray | None:
    """Least-squares T_map_cam on inlier correspondences with the configured noise model.

    The 'ray' model whitens every point by its RGB-D covariance (``focal_px`` needed);
    the 'isotropic' model weights 3D distances by the inverse squared inlier threshold.
    Plane pairs must already have aligned signs. Returns None when under-constrained.
    """
    cfg = config
    p_cam = np.asarray(p_cam, dtype=float).reshape(-1, 3)
    if cfg.refine_model == "ray" and focal_px is not None:
        z = p_cam[:, 2]
        axial = axial_sigma_m(
            z,
            cfg.refine_depth_sigma_a_m,
            cfg.refine_depth_sigma_b_per_m,
            cfg.refine_depth_sigma_z0_m,
        )
        lateral = np.abs(z) * cfg.refine_pixel_sigma_px / focal_px
        sqrt_info = solvers.ray_sqrt_information(p_cam, axial, lateral)
        weights, plane_weight = None, 1.0 / cfg.refine_plane_sigma_m**2
    else:
        scale = point_thresholds(p_cam, cfg) / cfg.point_inlier_m
        sqrt_info, weights, plane_weight = None, 1.0 / scale**2, cfg.plane_weight
    return solvers.refine_pose(
        T_map_cam,
        p_cam,
        p_map,
        planes_cam,
        planes_map,
        point_weights=weights,
        plane_weight=plane_weight,
        iterations=cfg.refine_iterations,
        point_sqrt_info=sqrt_info,
    )


def pose_inliers(
    corr: Correspondences, T_map_cam: np.ndarray, config: RegistrationConfig = DEFAULT_CONFIG
) -> RansacResult:
    """The inliers of ``corr`` at the pose ``T_map_cam`` (not refined): a failure, with the
    reason, when they score below ``min_inliers``."""
    prob = _Problem(corr, config)
    T = np.asarray(T_map_cam, dtype=float)  # noqa: N806
    idx, res, pairs = prob.inlier_sets(T)
    score = len(idx) + config.plane_score_weight * len(pairs)
    diag = {
        "point_correspondences": prob.M,
        "score": float(score),
        "num_point_inliers": int(len(idx)),
        "num_plane_inliers": int(len(pairs)),
        "inlier_rmse_m": float(np.sqrt(np.mean(res**2))) if len(res) else None,
        "best_kind": "given",
    }
    result = RansacResult(
        True,
        None,
        T,
        idx.astype(np.int64),
        res,
        np.array([(f, p) for f, p, _ in pairs], dtype=np.int64).reshape(-1, 2),
        diag,
    )
    if score < config.min_inliers:
        result.success, result.T_map_cam = False, np.eye(4)
        result.reason = (
            f"too few inliers at the given pose: {len(idx)} point + {len(pairs)} plane "
            f"(score {score:g}) < min_inliers {config.min_inliers:g}"
        )
    return result


def _needed_iterations(shares: dict[str, float], w: float, q: float, confidence: float) -> float:
    p = sum(share * w ** KINDS[k][0] * q ** KINDS[k][1] for k, share in shares.items())
    if p <= 0.0:
        return np.inf
    if p >= 1.0:
        return 1.0
    return float(np.log(1.0 - confidence) / np.log(1.0 - p))


def _shares(kinds: list[str], config: RegistrationConfig) -> dict[str, float]:
    """Shares of the randomly drawn kinds (3-plane sets are enumerated separately)."""
    rand = [k for k in kinds if k != "3pl"]
    if not rand:
        return {}
    plane_kinds = [k for k in rand if k != "3p"]
    if "3p" not in rand:
        return {k: 1.0 / len(plane_kinds) for k in plane_kinds}
    if not plane_kinds:
        return {"3p": 1.0}
    frac = config.plane_hypothesis_fraction
    weights = {"2p1pl": 2.0, "1p2pl": 1.0}
    total = sum(weights[k] for k in plane_kinds)
    out = {"3p": 1.0 - frac}
    out.update({k: frac * weights[k] / total for k in plane_kinds})
    return out


def ransac_register(
    corr: Correspondences,
    config: RegistrationConfig = DEFAULT_CONFIG,
    rng: np.random.Generator | None = None,
    T_guess: np.ndarray | None = None,
    prior: PosePrior | MotionGate | None = None,
) -> RansacResult:
    """Robustly estimate T_map_cam from point matches and candidate plane pairs.

    With a ``prior`` (the robot's kinematics), only hypotheses within its gate are scored
    (its pose among them), a refined pose that leaves the gate falls back to the prior's
    pose, and without any admissible consensus the inliers at the prior's pose decide."""
    rng = np.random.default_rng(0) if rng is None else rng
    prob = _Problem(corr, config)
    kinds = prob.available_kinds()
    n_pairs = len(prob.pair_f)
    diag: dict[str, Any] = {
        "point_correspondences": prob.M,
        "frame_planes": prob.F,
        "map_planes": prob.P,
        "plane_pairs": n_pairs,
    }
    if not kinds:
        return RansacResult(
            False,
            (
                f"too few correspondences: {prob.M} point matches, {prob.F} frame planes x "
                f"{prob.P} map planes (need 3 primitives: 3 points, 2 points + 1 plane, "
                f"1 point + 2 planes or 3 planes)"
            ),
            np.eye(4),
            diagnostics=diag,
        )
    max_score = prob.M + config.plane_score_weight * min(prob.F, prob.P)
    if max_score < config.min_inliers:
        return RansacResult(
            False,
            (
                f"too few correspondences: at most score {max_score:g} ({prob.M} point matches + "
                f"{config.plane_score_weight:g} x {min(prob.F, prob.P)} planes) < min_inliers "
                f"{config.min_inliers:g}"
            ),
            np.eye(4),
            diagnostics=diag,
        )

    shares = _shares(kinds, config)
    drawn: Counter = Counter()
    valid: Counter = Counter()
    nondegenerate: Counter = Counter()
    best = {"score": -1.0, "cost": np.inf, "T": None, "kind": None, "n_pts": 0, "n_pl": 0}

    def consider(kind: str, T: np.ndarray, ok: np.ndarray, ok_solver: np.ndarray) -> None:
        drawn[kind] += len(ok)
        nondegenerate[kind] += int(ok_solver.sum())
        if prior is not None and ok.any():
            ok = ok & prior.admits(T)
        if not ok.any():
            return
        T = T[ok]
        valid[kind] += len(T)
        score, cost, n_pts, n_pl = prob.score(T)
        # Highest score, then lowest truncated cost; first in order wins a full tie.
        i = int(np.lexsort((cost, -score))[0])
        if (score[i], -cost[i]) > (best["score"], -best["cost"]):
            best.update(
                score=float(score[i]),
                cost=float(cost[i]),
                T=T[i],
                kind=kind,
                n_pts=int(n_pts[i]),
                n_pl=int(n_pl[i]),
            )

    if prior is not None:
        one = np.ones(1, bool)
        consider("prior", np.asarray(prior.T_map_cam, dtype=float)[None], one, one)
    if T_guess is not None:
        one = np.ones(1, bool)
        consider("guess", np.asarray(T_guess, dtype=float)[None], one, one)

    budget = config.max_iterations
    if "3pl" in kinds:
        triples = prob.plane_triples(min(config.max_plane_triples, budget), rng)
        for start in range(0, len(triples), config.batch_size):
            chunk = triples[start : start + config.batch_size]
            consider("3pl", *prob.solve("3pl", np.zeros((len(chunk), 0), np.int64), chunk))

    needed = np.inf
    names = list(shares)
    while shares and sum(drawn.values()) - drawn["guess"] < budget:
        w = best["n_pts"] / prob.M if prob.M else 0.0
        q = best["n_pl"] / n_pairs if n_pairs else 0.0
        needed = _needed_iterations(shares, w, q, config.confidence)
        n_random = sum(drawn[k] for k in names)
        if n_random >= needed or best["score"] >= max_score:
            break
        n = int(min(config.batch_size, budget - (sum(drawn.values()) - drawn["guess"])))
        counts = rng.multinomial(n, [shares[k] for k in names])
        for kind, count in zip(names, counts, strict=True):
            if count == 0:
                continue
            a, b = KINDS[kind]
            pts = rng.integers(0, prob.M, (count, a)) if a else np.zeros((count, 0), np.int64)
            pls = rng.integers(0, n_pairs, (count, b)) if b else np.zeros((count, 0), np.int64)
            consider(kind, *prob.solve(kind, pts, pls))

    diag.update(
        iterations=int(sum(drawn.values())),
        needed_iterations=float(needed),
        hypotheses={k: int(v) for k, v in drawn.items()},
        valid_hypotheses={k: int(v) for k, v in valid.items()},
        best_kind=best["kind"],
        hypothesis_score=best["score"],
    )
    if best["T"] is None and prior is not None and prior.fallback:
        return pose_inliers(corr, prior.T_map_cam, config)
    if best["T"] is None:
        total = sum(drawn.values())
        if sum(nondegenerate.values()) == 0:
            reason = (
                f"degenerate: all {total} minimal sets were degenerate (collinear or "
                f"close points, parallel planes)"
            )
        else:
            reason = (
                f"no consensus: none of the {total} minimal sets was consistent with a "
                f"rigid motion (point distances, point-plane distances, normal angles)"
            )
        return RansacResult(False, reason, np.eye(4), diagnostics=diag)

    T = best["T"]
    idx, res, pairs = prob.inlier_sets(T)
    refined = 0
    for _ in range(config.refine_rounds):
        T_new = prob.refine(T, idx, pairs)
        if T_new is None:
            break
        if prior is not None and not prior.admits(T_new):
            break  # the refinement would leave what the kinematics allow
        T, refined = T_new, refined + 1
        idx, res, pairs = prob.inlier_sets(T)
    if prior is not None and refined == 0:
        refined = 1  # the hypothesis stands as the prior admitted it
    score = len(idx) + config.plane_score_weight * len(pairs)
    diag.update(
        refine_rounds_done=refined,
        score=float(score),
        num_point_inliers=int(len(idx)),
        num_plane_inliers=int(len(pairs)),
        inlier_rmse_m=float(np.sqrt(np.mean(res**2))) if len(res) else None,
    )
    result = RansacResult(
        True,
        None,
        T,
        idx.astype(np.int64),
        res,
        np.array([(f, p) for f, p, _ in pairs], dtype=np.int64).reshape(-1, 2),
        diag,
    )
    if score < config.min_inliers:
        result.success, result.T_map_cam = False, np.eye(4)
        result.reason = (
            f"no consensus: best hypothesis has {len(idx)} point + {len(pairs)} plane inliers "
            f"(score {score:g}) < min_inliers {config.min_inliers:g}"
        )
    elif refined == 0 and config.refine_rounds > 0:
        result.success, result.T_map_cam = False, np.eye(4)
        result.reason = (
            f"degenerate: the {len(idx)} point + {len(pairs)} plane inliers do not constrain "
            f"all six degrees of freedom"
        )
    return result
