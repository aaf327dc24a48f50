"""The contamination guard (method.md, section III-E, eq. 5).

A segment may not belong to two maps. Maps k != l are at risk of contamination on a frame
when one of their segments is

- (a) registered to both, ``S_r^k ∩ S_r^l``;
- (b) matched to both, ``S_m^k ∩ S_m^l``;
- (c) registered to one and matched to the other, ``S_r^k ∩ S_m^l``.

Such maps are still tracked (their poses estimated) but get no keyframe and do not split
on that frame; map management runs on the others (M̄).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

from gtsam_ip.management.classify import SegmentClasses


@dataclass(frozen=True)
class Contamination:
    """Two maps that share segments on one frame, and how."""

    maps: tuple[str, str]
    condition: str  # "a" registered/registered, "b" matched/matched, "c" registered/matched
    segments: tuple[int, ...]

    def to_dict(self) -> dict:
        return {
            "maps": list(self.maps),
            "condition": self.condition,
            "segments": list(self.segments),
        }


def find_contamination(classes: list[SegmentClasses]) -> list[Contamination]:
    """Every pair of maps at risk and the condition(s) that put them there (eq. 5).

    One entry per (pair, condition) with the shared segments; a pair may appear under
    several conditions.
    """
    out = []
    for a, b in itertools.combinations(classes, 2):
        pair = (a.map_id, b.map_id)
        for condition, shared in (
            ("a", a.registered & b.registered),
            ("b", a.matched & b.matched),
            ("c", (a.registered & b.matched) | (a.matched & b.registered)),
        ):
            if shared:
                out.append(Contamination(pair, condition, tuple(sorted(shared))))
    return out


def maps_at_risk(contamination: list[Contamination]) -> set[str]:
    """The ids of every map named by a contamination entry (M minus M̄)."""
    return {m for c in contamination for m in c.maps}
