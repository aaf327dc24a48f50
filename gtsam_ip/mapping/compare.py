"""Compare two maps within tolerances: the graph regression check of the fixtures.

Keyframes, factor counts, which keys each factor joins (kind, keyframe, landmark), the
variables, then poses and landmarks within the tolerances.

:func:`compare_maps` lists every difference in words (empty when the maps agree),
so that the fixture test can fail with a readable message and
``tools/regen_fixtures.py`` can say what a regeneration changed.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import gtsam
import numpy as np

from gtsam_ip.geometry import pose_delta
from gtsam_ip.mapping.object_map import ObjectMap


@dataclass(frozen=True)
class Tolerances:
    pose_translation_m: float = 0.001
    pose_rotation_deg: float = 0.05
    landmark_m: float = 0.002
    plane_angle_deg: float = 0.05
    plane_offset_m: float = 0.001


def _keys_by_kind(values: gtsam.Values) -> dict[str, set[int]]:
    out: dict[str, set[int]] = {}
    for key in values.keys():
        s = gtsam.Symbol(key)
        out.setdefault(chr(s.chr()), set()).add(int(s.index()))
    return out


def _fmt_keys(letter: str, idx: set[int], limit: int = 8) -> str:
    items = sorted(idx)
    shown = ", ".join(f"{letter}{i}" for i in items[:limit])
    return shown + (f", ... ({len(items)} in all)" if len(items) > limit else "")


def compare_maps(
    expected: ObjectMap, actual: ObjectMap, tol: Tolerances | None = None
) -> list[str]:
    """Differences between ``expected`` and ``actual``; an empty list when they agree."""
    tol = tol or Tolerances()
    diffs: list[str] = []
    kf_e = [kf.frame_index for kf in expected.keyframes]
    kf_a = [kf.frame_index for kf in actual.keyframes]
    if kf_e != kf_a:
        diffs.append(f"keyframes at frames {kf_a}, expected {kf_e}")
    counts_e, counts_a = expected.factor_counts(), actual.factor_counts()
    if counts_e != counts_a:
        diffs.append(f"factor counts {counts_a}, expected {counts_e}")
    joins_e = Counter((r.kind, r.keyframe, r.landmark) for r in expected.factors)
    joins_a = Counter((r.kind, r.keyframe, r.landmark) for r in actual.factors)
    if joins_e != joins_a:
        missing, extra = joins_e - joins_a, joins_a - joins_e
        diffs.append(
            f"factors join other keys: {sum(missing.values())} expected (kind, keyframe, "
            f"landmark) joins missing, e.g. {sorted(missing)[:3]}, {sum(extra.values())} "
            f"extra, e.g. {sorted(extra)[:3]}"
        )
    keys_e, keys_a = _keys_by_kind(expected.values), _keys_by_kind(actual.values)
    for letter in sorted(set(keys_e) | set(keys_a)):
        missing = keys_e.get(letter, set()) - keys_a.get(letter, set())
        extra = keys_a.get(letter, set()) - keys_e.get(letter, set())
        if missing:
            diffs.append(f"missing variables {_fmt_keys(letter, missing)}")
        if extra:
            diffs.append(f"extra variables {_fmt_keys(letter, extra)}")
    common = {k: keys_e.get(k, set()) & keys_a.get(k, set()) for k in keys_e}
    ve, va = expected.values, actual.values
    worst_t = worst_r = 0.0
    for i in sorted(common.get("x", set())):
        key = gtsam.symbol("x", i)
        dt, dr = pose_delta(ve.atPose3(key).matrix(), va.atPose3(key).matrix())
        worst_t, worst_r = max(worst_t, dt), max(worst_r, np.degrees(dr))
    if worst_t > tol.pose_translation_m or worst_r > tol.pose_rotation_deg:
        diffs.append(
            f"keyframe poses differ by up to {worst_t * 1e3:.3f} mm / {worst_r:.4f} deg "
            f"(tolerance {tol.pose_translation_m * 1e3:g} mm / {tol.pose_rotation_deg:g} deg)"
        )
    worst_l = 0.0
    for j in sorted(common.get("l", set())):
        key = gtsam.symbol("l", j)
        worst_l = max(worst_l, float(np.linalg.norm(ve.atPoint3(key) - va.atPoint3(key))))
    if worst_l > tol.landmark_m:
        diffs.append(
            f"point landmarks differ by up to {worst_l * 1e3:.3f} mm "
            f"(tolerance {tol.landmark_m * 1e3:g} mm)"
        )
    worst_a = worst_d = 0.0
    for j in sorted(common.get("p", set())):
        key = gtsam.symbol("p", j)
        pe, pa = ve.atOrientedPlane3(key), va.atOrientedPlane3(key)
        ce, ca = pe.planeCoefficients(), pa.planeCoefficients()
        cos = float(np.clip(np.dot(ce[:3], ca[:3]), -1.0, 1.0))
        worst_a = max(worst_a, float(np.degrees(np.arccos(cos))))
        worst_d = max(worst_d, abs(float(ce[3] - ca[3])))
    if worst_a > tol.plane_angle_deg or worst_d > tol.plane_offset_m:
        diffs.append(
            f"plane landmarks differ by up to {worst_a:.4f} deg / {worst_d * 1e3:.3f} mm "
            f"(tolerance {tol.plane_angle_deg:g} deg / {tol.plane_offset_m * 1e3:g} mm)"
        )
    return diffs
