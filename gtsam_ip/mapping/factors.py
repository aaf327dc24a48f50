"""A map's factors as the project's own records, from which its GTSAM graph is built.

Why records: GTSAM cannot serialise plane factors (api_notes), a graph with removed factors
keeps empty slots that break anything holding factor indices, and a splitter must route
every factor by its keys, its keyframe and the segment its measurement came from. So a map
keeps each factor as a :class:`FactorRecord` (kind, keys, measurement, noise, keyframe,
segment) and builds the GTSAM factor from it; records are saved, loaded and partitioned as
they are, and the graph is rebuilt from them whenever it must change other than by growth.

Kinds and their GTSAM factors:

- ``point``: ``GenericStereoFactor3D`` between ``X(keyframe)`` and ``L(landmark)``; measured
  ``(uL, uR, v)`` (px, virtual stereo), noise the 3x3 covariance (px^2), Huber-wrapped when
  ``huber_k > 0``.
- ``plane``: ``OrientedPlane3Factor`` between ``X(keyframe)`` and ``P(landmark)``; measured
  ``[n, d]`` in the keyframe's camera frame (unit normal, ``d >= 0``), noise the three sigmas
  (rad, rad, m).
- ``pose_prior``: ``PriorFactorPose3`` on ``X(keyframe)``; measured the 4x4 ``T_map_cam``,
  noise six sigmas (rad x3, m x3). ``role`` says why it is there: ``gauge`` (the map frame),
  ``weak`` (a keyframe with too few re-observations), ``split`` (a keyframe pose copied into
  a map split from another, held where the parent's whole graph put it).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import gtsam
import numpy as np
from gtsam.symbol_shorthand import L, P, X

from gtsam_ip.mapping.noise_models import diagonal_noise, robust_gaussian

POINT, PLANE, POSE_PRIOR = "point", "plane", "pose_prior"
KINDS = (POINT, PLANE, POSE_PRIOR)
PRIOR_ROLES = ("gauge", "weak", "split")


@dataclass
class FactorRecord:
    """One factor of a map (module docstring for the fields of each kind)."""

    kind: str
    keyframe: int  # k of X(k)
    landmark: int = -1  # j of L(j) or P(j); -1 for a pose prior
    measured: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    noise: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    huber_k: float = 0.0  # point factors: Huber threshold on the whitened residual, 0 = none
    segment: int = -1  # the frame's segment id of the measurement, -1 for priors
    role: str = ""  # pose priors: "gauge", "weak" or "split"

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown factor kind {self.kind!r}")
        self.measured = np.asarray(self.measured, dtype=float)
        self.noise = np.asarray(self.noise, dtype=float)
        shapes = {POINT: ((3,), (3, 3)), PLANE: ((4,), (3,)), POSE_PRIOR: ((4, 4), (6,))}
        want_m, want_n = shapes[self.kind]
        if self.measured.shape != want_m or self.noise.shape != want_n:
            raise ValueError(
                f"{self.kind} factor: measured {self.measured.shape} / noise {self.noise.shape},"
                f" expected {want_m} / {want_n}"
            )
        if self.kind == POSE_PRIOR:
            if self.role not in PRIOR_ROLES:
                raise ValueError(f"pose prior role {self.role!r} is not one of {PRIOR_ROLES}")
        elif self.landmark < 0:
            raise ValueError(f"{self.kind} factor without a landmark id")

    @property
    def pose_key(self) -> int:
        return X(self.keyframe)

    @property
    def landmark_key(self) -> int | None:
        if self.kind == POINT:
            return L(self.landmark)
        if self.kind == PLANE:
            return P(self.landmark)
        return None

    def keys(self) -> tuple[int, ...]:
        lk = self.landmark_key
        return (self.pose_key,) if lk is None else (self.pose_key, lk)

    def copy(self) -> FactorRecord:
        return dataclasses.replace(self, measured=self.measured.copy(), noise=self.noise.copy())

    def factor(self, calibration: gtsam.Cal3_S2Stereo | None = None) -> gtsam.NonlinearFactor:
        """The GTSAM factor; point records need their keyframe's stereo ``calibration``."""
        if self.kind == POINT:
            if calibration is None:
                raise ValueError("a point factor needs its keyframe's stereo calibration")
            uL, uR, v = self.measured  # noqa: N806
            return gtsam.GenericStereoFactor3D(
                gtsam.StereoPoint2(uL, uR, v),
                robust_gaussian(self.noise, self.huber_k),
                self.pose_key,
                L(self.landmark),
                calibration,
            )
        if self.kind == PLANE:
            return gtsam.OrientedPlane3Factor(
                self.measured,
                diagonal_noise(self.noise),
                self.pose_key,
                P(self.landmark),
            )
        return gtsam.PriorFactorPose3(
            self.pose_key,
            pose3(self.measured),
            diagonal_noise(self.noise),
        )


def pose3(T: np.ndarray) -> gtsam.Pose3:  # noqa: N803
    """A Pose3 from a 4x4 transform, re-orthonormalising its rotation (SVD)."""
    T = np.asarray(T, dtype=float)  # noqa: N806
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise ValueError(f"expected a finite 4x4 transform, got shape {T.shape}")
    U, _, Vt = np.linalg.svd(T[:3, :3])  # noqa: N806
    R = U @ Vt  # noqa: N806
    if np.linalg.det(R) < 0:
        raise ValueError("the transform's rotation is a reflection")
    return gtsam.Pose3(gtsam.Rot3(R), T[:3, 3].copy())


# ---------------------------------------------------------------------- arrays
_KIND_CODE = {k: i for i, k in enumerate(KINDS)}
_ROLE_CODE = {"": 0, **{r: i + 1 for i, r in enumerate(PRIOR_ROLES)}}
_MEASURED_SIZE, _NOISE_SIZE = 16, 9


def records_to_arrays(records: list[FactorRecord]) -> dict[str, np.ndarray]:
    """Column arrays of ``records`` (for ``.npz``): measurement and noise flattened and
    zero-padded to 16 and 9 values."""
    n = len(records)
    measured = np.zeros((n, _MEASURED_SIZE))
    noise = np.zeros((n, _NOISE_SIZE))
    for i, r in enumerate(records):
        measured[i, : r.measured.size] = r.measured.ravel()
        noise[i, : r.noise.size] = r.noise.ravel()
    return {
        "kind": np.array([_KIND_CODE[r.kind] for r in records], np.int8),
        "keyframe": np.array([r.keyframe for r in records], np.int64),
        "landmark": np.array([r.landmark for r in records], np.int64),
        "segment": np.array([r.segment for r in records], np.int64),
        "huber_k": np.array([r.huber_k for r in records], float),
        "role": np.array([_ROLE_CODE[r.role] for r in records], np.int8),
        "measured": measured,
        "noise": noise,
    }


def records_from_arrays(a: dict[str, np.ndarray]) -> list[FactorRecord]:
    """The inverse of :func:`records_to_arrays`; ValueError on malformed columns."""
    kinds, roles = list(KINDS), ["", *PRIOR_ROLES]
    n = len(a["kind"])
    for name in ("keyframe", "landmark", "segment", "huber_k", "role", "measured", "noise"):
        if len(a[name]) != n:
            raise ValueError(f"factor column {name!r} has {len(a[name])} rows for {n} factors")
    sizes = {POINT: ((3,), (3, 3)), PLANE: ((4,), (3,)), POSE_PRIOR: ((4, 4), (6,))}
    out = []
    for i in range(n):
        code = int(a["kind"][i])
        if not 0 <= code < len(kinds):
            raise ValueError(f"factor {i}: unknown kind code {code}")
        kind = kinds[code]
        (sm, sn) = sizes[kind]
        out.append(
            FactorRecord(
                kind=kind,
                keyframe=int(a["keyframe"][i]),
                landmark=int(a["landmark"][i]),
                measured=a["measured"][i, : int(np.prod(sm))].reshape(sm).astype(float),
                noise=a["noise"][i, : int(np.prod(sn))].reshape(sn).astype(float),
                huber_k=float(a["huber_k"][i]),
                segment=int(a["segment"][i]),
                role=roles[int(a["role"][i])],
            )
        )
    return out
