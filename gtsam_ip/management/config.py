"""Configuration of map management: classification, contamination, splitting, novel segments.

Defaults are the paper's numbers where it gives one (delta_r = 0.7, alpha_m = 10); the
others are this project's choices, each measured where docs/design.md says so.
"""

from __future__ import annotations

from dataclasses import dataclass

from gtsam_ip.config import ConfigSection, bounded


@dataclass(frozen=True)
class ManagementConfig(ConfigSection):
    """Settings of the layer above the single maps (``gtsam_ip.management``)."""

    # --- segment classification (Algorithm 1, eqs. 2-4)
    registered_ratio: float = bounded(
        0.7,
        0.0,
        1.0,
        doc="delta_r: a segment is registered to a map when its inlier ratio (eq. 2) exceeds "
        "this (paper: 0.7).",
    )
    registered_denominator: str = bounded(
        "matched",
        choices=("matched", "segment"),
        doc="Denominator of the inlier ratio: 'matched' |S ∩ J| (the segment's points whose "
        "descriptors matched a landmark of the map: the points the map could register) or "
        "'segment' |S| (the paper's eq. 2, every point of the segment). With |S| a static "
        "scene seen again has table ratios of 0.45-0.66 (points without a landmark yet), "
        "which would split the static map; docs/design.md has the comparison.",
    )
    min_registered_inliers: int = bounded(
        5,
        0,
        100_000,
        doc="A cluster segment also needs at least this many inliers |S ∩ I| to be "
        "registered, so that a segment with two matches is not 'registered' by a ratio of 1.",
    )
    matched_threshold: int = bounded(
        10,
        0,
        100_000,
        doc="alpha_m: a segment that is not registered is matched to a map when more than this "
        "many of its points matched the map's descriptors, |S ∩ J| > alpha_m (paper: 10).",
    )

    # --- splitting (Algorithm 2)
    split_mode: str = bounded(
        "history",
        choices=("history", "plain"),
        doc="'history' (method.md decision 1): the half that keeps the dominant motion "
        "continues the parent's graph minus the moved landmarks; the moved half gets the moved "
        "landmarks with their past observations, copies of the past keyframe poses and the "
        "current frame as a keyframe posed by segment-based registration. 'plain' (the "
        "paper): two new maps from the current frame's registered and matched segments.",
    )
    split_motion_agree_m: float = bounded(
        0.01,
        0.0,
        1.0,
        doc="Matched segments whose own motions (segment-based registration) agree within "
        "this translation (m) ...",
    )
    split_motion_agree_rad: float = bounded(
        0.05,
        0.0,
        3.1416,
        doc="... and this rotation (rad) form one moved map; others form maps of their own.",
    )
    split_min_displacement_m: float = bounded(
        0.02,
        0.0,
        1.0,
        doc="A group of matched segments splits off only when its own motion moves its centroid "
        "more than this (m, at 1 m depth; times depth^2 beyond, as the registration's inlier "
        "threshold) from where the dominant motion puts it ...",
    )
    split_min_rotation_rad: float = bounded(
        0.087,
        0.0,
        3.1416,
        doc="... or turns it more than this (rad); otherwise the segments followed the map up to "
        "the noise of a poorly registered frame (real sensors: motion blur, colour-depth "
        "offsets) and nothing splits.",
    )
    split_landmark_radius_m: float = bounded(
        0.02,
        0.0,
        1.0,
        doc="History split: a parent landmark not seen in the split frame, and a past keyframe "
        "cloud point, go to a moved map when that map's nearest moved landmark is nearer than "
        "the nearest landmark that stayed and within this distance (m); otherwise it stays.",
    )
    split_keyframe_prior_sigma: float = bounded(
        0.001,
        1e-6,
        1.0,
        doc="History split: sigma (rad and m) of the prior that holds each keyframe pose copied "
        "into a moved map where the parent's whole graph put it.",
    )

    split_min_keyframe_support: int = bounded(
        10,
        0,
        100_000,
        doc="History split: a keyframe the half that keeps the dominant motion holds with fewer "
        "observations than this (points, plus 3 per plane) gets a split prior at its pose, so "
        "that a keyframe whose landmarks mostly moved away cannot leave the graph "
        "underdetermined.",
    )
    split_frame_min_inliers: int = bounded(
        5,
        0,
        100_000,
        doc="History split: a frame before the split stays in a child's trajectory only when "
        "at least this many of its registration inliers observed the child's landmarks (else "
        "that part was not seen, or had already moved, in that frame).",
    )

    # --- static map
    support_plane_min_points: int = bounded(
        50,
        0,
        10_000_000,
        doc="The static map's support plane is its plane landmark with the most accumulated "
        "inlier points, if it has at least this many; after a split the static map is the "
        "half that holds it (else the half that keeps the dominant motion).",
    )

    # --- final refinement
    min_refine_inliers: float = bounded(
        10.0,
        3.0,
        100_000.0,
        doc="Final refinement: a frame's pose is re-solved only when its inliers that still "
        "observe landmarks of the map (a split may have taken the others) score at least this "
        "(points + registration.plane_score_weight x planes; registration's min_inliers is 10).",
    )
