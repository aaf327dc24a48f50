"""The contamination guard (method.md, section III-E, eq. 5).

A segment may not belong to two maps. Maps k != l are at risk of contamination on a frame
when one of their segments is

- (a) registered to both, ``S_r^k ∩ S_r^l``;
- (b) matched to both, ``S_m^k ∩ S_m^l``;
- (c) registered to one and matched to the other, ``S_r^k ∩ S_m^l``.

Such maps are still tracked (their poses estimated) but get no keyframe and do not split
on that frame; map management runs on the others (M̄).

Before the guard, depth settles claims keypoints cannot (:func:`resolve_by_coverage`): a
segment two maps claim (by keypoints, or by depth for a keypoint-poor one) goes to the one
whose latest frame saw that space.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

from gtsam_ip.management.classify import SegmentClasses
from gtsam_ip.management.config import ManagementConfig

if TYPE_CHECKING:  # pragma: no cover
    from gtsam_ip.management.evidence import MapEvidence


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


def resolve_by_coverage(
    classes: list[SegmentClasses],
    evidence: Mapping[str, MapEvidence],
    config: ManagementConfig,
    seniority: Mapping[str, tuple] | None = None,
    same_object: Callable[[str, str], bool] | None = None,
) -> list[dict]:
    """Segments two maps claim (registered to or matched with both: by keypoints, or, a
    keypoint-poor segment, registered by depth) that the depth says belong to one. Against
    the claiming map whose latest frame saw most of the segment's space (at least
    ``dense_min_coverage`` of it), a map that saw at most ``contamination_coverage_ratio``
    of that gives it up; then the same against the one that saw most of it where its
    surface is now (agreeing depth). Evidence must be valid.
    Identical objects share descriptors, an object's own map and the static map it left
    share landmarks; where the surface was seen is the segment the map's. A map that gives
    a segment up holds it as unmatched, except a keypoint-poor one (registered by depth
    alone), which stays in no class, as Algorithm 1 has it. ``classes`` are changed in
    place; what was given up, with the coverages, is returned (``contamination_resolved``
    events).

    Object maps that both saw the segment's surface where it is now (agreeing on at least
    ``duplicate_min_agreement`` of it) and whose models stand in one place
    (``same_object(k, l)``) are two maps of one object (a map lost for a frame while its
    object started another); with ``config.duplicate_claims_to_senior``, ``seniority`` (per
    object map, smaller first: e.g. fewer keyframes last, then younger) and ``same_object``,
    the first keeps the segment and the others that are its object give it up. Static maps
    are never in ``seniority`` and never take part."""
    by_map = {c.map_id: c for c in classes}
    claims: dict[int, list[str]] = {}
    for c in classes:
        for s in c.registered | c.matched:
            claims.setdefault(s, []).append(c.map_id)
    out = []
    for s, owners in sorted(claims.items()):
        if len(owners) < 2:
            continue
        seen = {}
        for k in owners:
            ev = evidence.get(k)
            e = None if ev is None or not ev.valid else ev.segments.get(s)
            if e is not None and e.samples:
                # Where the map saw anything of the segment's space, and where it saw the
                # surface where it is now.
                seen[k] = (min(e.coverage, 1.0), min(e.agree / e.samples, 1.0))
        given_up: set[str] = set()
        for measure in (0, 1):
            left = {k: v[measure] for k, v in seen.items() if k not in given_up}
            if len(left) < 2 or max(left.values()) < config.dense_min_coverage:
                continue
            best = max(left.values())
            given_up |= {
                k for k, v in left.items() if v <= config.contamination_coverage_ratio * best
            }
        twins = [
            k
            for k, v in seen.items()
            if k not in given_up
            and v[1] >= config.duplicate_min_agreement
            and k in (seniority or {})
        ]
        if config.duplicate_claims_to_senior and same_object is not None and len(twins) > 1:
            twins.sort(key=lambda k: seniority[k])
            given_up |= {k for k in twins[1:] if same_object(twins[0], k)}
        if not given_up:
            continue
        for k in given_up:
            c = by_map[k]
            ignored = s in c.dense  # keypoint-poor: Algorithm 1 ignores it
            c.registered.discard(s)
            c.dense.discard(s)
            c.matched.discard(s)
            if not ignored:
                c.unmatched.add(s)
        out.append(
            {
                "segment": int(s),
                "kept_by": sorted(set(seen) - given_up),
                "given_up_by": sorted(given_up),
                "coverage": {k: round(v[0], 3) for k, v in seen.items()},
                "agreeing": {k: round(v[1], 3) for k, v in seen.items()},
            }
        )
    return out
