"""Segment classification (method.md, Algorithm 1, eqs. 2-4).

For frame i and each map k every non-ignored segment falls in exactly one of three sets:

- registered S_r^k: it followed the map's dominant motion, ``|S ∩ I| / D > delta_r`` with
  D the configured denominator (``|S ∩ J|`` by default, the paper's ``|S|`` as an option)
  and at least ``min_registered_inliers`` inliers. A plane segment's points decide the same
  way when some of them matched (its plane being an inlier stands in for the minimum inlier
  count); a plane segment without matched points is registered when its plane is an inlier
  of a plane landmark of the map (method.md decision 2, where the plane alone decided: on
  real sensors a plane fitted to noisy depth misses its landmark's gates often while its
  texture registers, and a push along the table keeps the table plane an inlier of the
  pushed object's motion, so the points are the better witness);
- matched S_m^k: otherwise, when ``|S ∩ J| > alpha_m``: the map's descriptors were seen
  again but did not follow its motion;
- unmatched S_u^k: the rest.

A map whose registration failed has no registered segments by keypoints (its matched set
is still computed: J does not depend on the pose).

Depth evidence (:mod:`gtsam_ip.management.evidence`, ``ManagementConfig.evidence``) extends
the classification where keypoints cannot speak: the paper's |S| >= 20 stays the rule for
keypoint evidence alone, and a keypoint-poor segment (ignored by Algorithm 1) is

- registered to the map (``dense``) when its depth agrees with the map's latest frame at the
  map's pose (``dense_registered_fraction`` over ``dense_min_coverage`` of it), so that an
  object map with few keypoints keeps its segment; so is any segment that agrees with a
  map whose keypoints failed on the frame but which the dense step or the kinematics
  tracked (a static map on a plain table keeps its table when a textured object's push
  leaves it too few inliers);
- ``changed`` for the map when its depth disagrees with what the map saw (``change_fraction``):
  something moved there; against the static map such a segment starts a map of its own.

Keypoint-rich segments keep Algorithm 1's class; their ``changed`` flag (also recorded) is
what a split's confirmation and the novel-segment rule read.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from gtsam_ip.frontend.measurements import FrameMeasurements
from gtsam_ip.management.config import ManagementConfig
from gtsam_ip.registration.types import RegistrationResult, SegmentCounts

if TYPE_CHECKING:  # pragma: no cover
    from gtsam_ip.management.evidence import MapEvidence

REGISTERED, MATCHED, UNMATCHED = "registered", "matched", "unmatched"


@dataclass
class SegmentClasses:
    """The three-way partition of a frame's active segments for one map."""

    map_id: str
    registered: set[int] = field(default_factory=set)
    matched: set[int] = field(default_factory=set)
    unmatched: set[int] = field(default_factory=set)
    #: Of ``registered``: the keypoint-poor segments registered by depth alone.
    dense: set[int] = field(default_factory=set)
    #: Segments whose depth disagrees with what the map saw (any class, or keypoint-poor).
    changed: set[int] = field(default_factory=set)

    def of(self, segment_id: int) -> str | None:
        """The class of a segment, None for a segment that was not classified (ignored)."""
        for name, ids in ((REGISTERED, self.registered), (MATCHED, self.matched)):
            if segment_id in ids:
                return name
        return UNMATCHED if segment_id in self.unmatched else None

    def to_dict(self) -> dict[str, list[int]]:
        out = {
            REGISTERED: sorted(self.registered),
            MATCHED: sorted(self.matched),
            UNMATCHED: sorted(self.unmatched),
        }
        if self.dense:
            out["dense"] = sorted(self.dense)
        if self.changed:
            out["changed"] = sorted(self.changed)
        return out


def classify_segment(counts: SegmentCounts, is_plane: bool, config: ManagementConfig) -> str:
    """The class of one segment from its tallies against one map (module docstring)."""
    denominator = (
        counts.num_matched if config.registered_denominator == "matched" else counts.num_points
    )
    ratio = counts.num_inliers / denominator if denominator else 0.0
    points_follow = ratio > config.registered_ratio
    enough = counts.num_inliers >= config.min_registered_inliers
    if is_plane and denominator == 0:
        # No point to judge by: the plane decides.
        if counts.plane_inlier:
            return REGISTERED
    elif points_follow and (enough or (is_plane and counts.plane_inlier)):
        # The points decide, for planes too: a plane fitted to noisy depth can miss its
        # landmark's gates while its texture registers, and an in-plane push keeps the
        # plane an inlier of the pushed object's motion while the table's points stay.
        return REGISTERED
    if counts.num_matched > config.matched_threshold:
        return MATCHED
    return UNMATCHED


def classify_frame(
    meas: FrameMeasurements,
    map_id: str,
    registration: RegistrationResult,
    config: ManagementConfig,
    evidence: MapEvidence | None = None,
) -> SegmentClasses:
    """Algorithm 1 for one map: the partition of ``meas``'s non-ignored segments; with the
    map's depth ``evidence`` (None: none on this frame), keypoint-poor segments registered by
    depth and every segment's change flag too (module docstring)."""
    out = SegmentClasses(map_id)
    use_evidence = evidence is not None and config.evidence
    for s in meas.segments:
        if use_evidence and evidence.changed(s.id, config):
            out.changed.add(s.id)
        # By depth: a keypoint-poor segment, or any segment of a map tracked on this frame
        # by the dense step or the kinematics alone (its evidence is at that pose), where
        # the map saw it is the map's, not a novel one for another map to take.
        by_depth = s.ignored or not registration.success
        if by_depth and use_evidence and s.id not in out.changed and evidence.agrees(s.id, config):
            out.registered.add(s.id)
            out.dense.add(s.id)
            continue
        if s.ignored:
            continue
        counts = registration.per_segment.get(s.id)
        if counts is None:
            out.unmatched.add(s.id)
            continue
        if not registration.success:
            # No pose, no inliers: matched or unmatched only.
            counts = SegmentCounts(counts.num_points, 0, counts.num_matched, False)
        {REGISTERED: out.registered, MATCHED: out.matched, UNMATCHED: out.unmatched}[
            classify_segment(counts, s.kind == "plane", config)
        ].add(s.id)
    return out
