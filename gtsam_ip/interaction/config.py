"""Settings of the closed interactive-perception loop: what the robot takes from its maps, the
rules of an episode (the paper's where it has one), the policies' preferences, the grasps."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from gtsam_ip.config import ConfigSection, bounded, load_yaml_mapping
from gtsam_ip.grasping.antipodal import GraspConfig

#: Grasp-cloud completions (gtsam_ip.grasping.completion).
COMPLETIONS = ("mirror", "none")


@dataclass(frozen=True)
class InteractionConfig(ConfigSection):
    """The closed loop (gtsam_ip.interaction; docs/interaction.md)."""

    # ---------------------------------------------------------------- what the maps give
    min_hypothesis_points: int = bounded(
        30, 1, 100000, doc="A map or cluster with fewer model points is not an object hypothesis."
    )
    lost_maps_act: bool = bounded(
        False,
        doc="Whether an object map that did not register the latest frame is still pushed "
        "and grasped (its pose is where its object was, not where it is: knocked over, "
        "pushed beyond its model's reach). Off: it is left out until it registers again, "
        "and what the frame shows of its object is a cluster like any other.",
    )
    unsegmented_maps_act: bool = bounded(
        False,
        doc="Whether an object map that registered the latest frame but holds none of its "
        "segments is still pushed and grasped. Such a pose is not the object's: a "
        "self-similar texture registered a tile off, or two maps of one object claim its "
        "segment and the contamination guard holds both back. Off: it is left out like a "
        "lost map, and its object's segment is a cluster like any other (in the closed-loop "
        "benchmark at 76a44a9, 107 of 1169 pushes went to such maps and moved no object).",
    )
    carve_free_space: bool = bounded(
        True,
        doc="An object map's model points that the latest frame sees through (free space: "
        "the measured depth lies beyond them all around, carve_window_px, by more than "
        "carve_margin_m) are left out of its hypothesis. A model is the union of the map's "
        "keyframes; where its objects moved apart between them (a cluster still one map), "
        "or its pose is off, some of it stands where the camera now sees the table, and a "
        "push planned on it meets nothing. Points the frame cannot see (behind the object, "
        "out of view, no depth) stay. A map left with fewer than min_hypothesis_points is "
        "not a hypothesis on the frame.",
    )
    carve_margin_m: float = bounded(
        0.02, 0.0, 1.0, doc="... how far beyond a point the depth must lie (m) ..."
    )
    carve_window_px: int = bounded(
        4,
        0,
        50,
        doc="... in every pixel within this many pixels of its projection (a few mm of pose "
        "error puts a silhouette's points on the background behind it).",
    )
    push_motion_gate: bool = bounded(
        True,
        doc="A pushed object map's registration on the next frame keeps to what the push "
        "can have done (registration/types.py MotionGate): its model's centroid moved along "
        "the push, from not at all to the push's distance (push_gate_margin_m beyond "
        "either end, push_gate_side_m to either side), turned at most push_gate_turn_rad. "
        "Identical objects and self-similar textures give other consensuses (the unmoved "
        "twin, a tiled box turned half round); without an admissible one the registration "
        "fails and the recovery, held to the same gate, or the depth goes on.",
    )
    push_gate_margin_m: float = bounded(
        0.03, 0.0, 1.0, doc="... how far behind its start or beyond the push's end (m) ..."
    )
    push_gate_side_m: float = bounded(
        0.04, 0.0, 1.0, doc="... how far to either side of the push's line (m) ..."
    )
    push_gate_turn_rad: float = bounded(1.0, 0.0, 3.2, doc="... and the most it turned (rad).")
    touch_distance_m: float = bounded(
        0.01, 0.0, 0.2, doc="Two hypotheses whose clouds come this close touch (m)."
    )
    obstacle_spacing_m: float = bounded(
        0.005,
        0.002,
        0.1,
        doc="Hypotheses are obstacles to the planners as their completed volume (mirror image "
        "and columns down to the support), one point per voxel this wide, each an octree "
        "leaf of that size (m).",
    )
    support_max_tilt_rad: float = bounded(
        0.35,
        0.0,
        1.5,
        doc="The support is the static map's plane landmark whose normal is within this of "
        "the robot base's z axis (rad).",
    )
    support_extent_percentile: float = bounded(
        99.0,
        50.0,
        100.0,
        doc="The support rectangle bounds the plane's inlier points between this percentile "
        "and its complement along each side (outliers at the edges left out).",
    )
    support_thickness_m: float = bounded(
        0.05, 0.001, 2.0, doc="The slab below the support plane the planners keep clear of (m)."
    )
    support_overhang_m: float = bounded(
        0.0,
        0.0,
        0.5,
        doc="A cluster counts as standing on the support when its centroid is over the "
        "rectangle grown by this (m) ...",
    )
    min_object_height_m: float = bounded(0.005, 0.0, 1.0, doc="... and between this ...")
    max_object_height_m: float = bounded(
        0.4, 0.0, 5.0, doc="... and this height above the plane (m)."
    )
    # ------------------------------------------------------------------- the episode
    pushes_per_hypothesis: int = bounded(
        3,
        0,
        100,
        doc="The push budget: this many pushes per object hypothesis the loop has seen (the "
        "most at any decision, grasped ones included; a hypothesis counts as its object "
        "proposals); max_pushes overrides it.",
    )
    max_pushes: int = bounded(
        0, 0, 10000, doc="A total push budget for the episode; 0 uses pushes_per_hypothesis."
    )
    max_interactions: int = bounded(
        100, 1, 100000, doc="The most interactions (pushes and grasps) of one episode."
    )
    grasp_min_keyframes: int = bounded(
        3,
        1,
        1000,
        doc="A map with at least this many keyframes (the paper: more than two), one of "
        "them added since it was made (it moved as one body), is taken as singulated and "
        "a grasp is attempted.",
    )
    grasp_stalled_pushes: int = bounded(
        2,
        0,
        1000,
        doc="A map pushed this many times since it last gained a keyframe (or was made) is "
        "taken as singulated all the same, and a grasp is attempted: a keypoint-poor or "
        "self-similar object, tracked by depth, whose views add no keyframe, would be "
        "pushed until the budget is spent. 0: the keyframe rule alone (the paper's).",
    )
    reborn_radius_m: float = bounded(
        0.2,
        0.0,
        10.0,
        doc="... and a map made on the frame after a push whose target's map was lost there "
        "(a keypoint-poor object's map loses it when it moves; its new place starts another "
        "map), the nearest to the target's centroid before the push and within this of it, "
        "is that object's: it goes on counting the pushes without a keyframe.",
    )
    grasp_after_every_push: bool = bounded(
        False,
        doc="Attempt a grasp on a pushed map after every push, whatever its keyframes, and "
        "put it back down (the paper's experiment of grasp success against keyframes).",
    )
    grasp_needs_clearance: bool = bounded(
        True,
        doc="A map that touches another hypothesis (touch_distance_m) is not grasped, "
        "singulated or not by the keyframe rule: it is pushed on (in clutter the jaw meets "
        "the neighbour, and grasps of touching objects failed: 0 of 5 on cluster_four). "
        "False: the paper's rule alone.",
    )
    max_grasp_attempts: int = bounded(
        2,
        1,
        100,
        doc="Failed (or refused) grasps of one map before it is left alone: no more grasps, "
        "and 'singulate' pushes it only when nothing else is left.",
    )
    grasp_max_approach_rad: float = bounded(
        1.4,
        0.0,
        3.2,
        doc="Grasp candidates whose approach is more than this from the line out of the "
        "arm's first joint through the grasp are dropped (the arm cannot come from there).",
    )
    grasp_min_score: float = bounded(
        0.4,
        0.0,
        1.0,
        doc="Grasp candidates scoring below this are not tried (the map is pushed on "
        "instead, to show another side). Measured over 935 attempted grasps of the "
        "closed-loop benchmarks: 26 % of those below 0.4 held their object, 74-97 % above.",
    )
    grasp_candidates_planned: int = bounded(
        20, 1, 1000, doc="Grasp candidates tried with IK, in rank order, per grasp attempt."
    )
    grasp_picture_candidates: int = bounded(
        10,
        0,
        1000,
        doc="A grasp's picture (pictures/grasp_<k>_<map>.png) draws this many of its top "
        "candidates, and every one down to the executed candidate's rank.",
    )
    grasp_completion: str = bounded(
        "mirror",
        choices=COMPLETIONS,
        doc="How the model cloud is completed before grasp proposals: its mirror images about "
        "two vertical mid-planes, the one parallel to the footprint's side facing the camera "
        "and the one across it (the unseen sides), or not at all.",
    )
    grasp_approach_m: float = bounded(
        0.1, 0.0, 0.5, doc="The hand comes in along its approach axis from this far back (m)."
    )
    grasp_lift_m: float = bounded(0.1, 0.0, 0.5, doc="A grasp lifts the object this high (m).")
    grasp_hold_s: float = bounded(1.0, 0.0, 10.0, doc="... and holds it this long (s).")
    grasp_success_lift_m: float = bounded(
        0.05,
        0.0,
        0.5,
        doc="Scoring: a grasp succeeded when its object rose at least this much and is "
        "between the fingers after the hold (m).",
    )
    ik_max_restarts: int = bounded(
        20,
        1,
        100000,
        doc="The planners' IK gives up after this many restarts (IKConfig.max_restarts), not "
        "after a time, so that a seeded episode repeats exactly on a busy machine.",
    )
    push_candidates: int = bounded(
        40,
        1,
        10000,
        doc="Push candidates (map, contact point, direction) planned, in the policy's order, "
        "before a decision gives up as nothing plannable.",
    )
    brush_candidates: int = bounded(
        10,
        0,
        10000,
        doc="When every candidate of a decision is refused, this many of those refused for a "
        "collision (the best first) are planned again with the hand allowed to brush the other "
        "hypotheses on the push line (in touching clutter every line touches a neighbour, "
        "which then moves too); the pre-push pose, the descent and the rest of the arm still "
        "keep clear of them. 0: never.",
    )
    refused_angle_rad: float = bounded(
        0.2,
        0.0,
        3.2,
        doc="Within one decision, a candidate pushing the same part within this of a "
        "direction the planner refused is skipped (rad) ...",
    )
    refused_radius_m: float = bounded(
        0.025,
        0.0,
        1.0,
        doc="... as is one whose hand starts within this of a start the planner refused (m).",
    )
    # ------------------------------------------------------------- the policies' choices
    several_objects_weight: float = bounded(
        1.0,
        0.0,
        100.0,
        doc="'singulate': how much pushing a hypothesis gains for each object proposal it "
        "holds beyond one ...",
    )
    unmoved_weight: float = bounded(
        1.5,
        0.0,
        100.0,
        doc="... for being a cluster of the static map (it never moved: the objects in it "
        "are not discovered yet) ...",
    )
    unconfirmed_weight: float = bounded(
        0.5,
        0.0,
        100.0,
        doc="... for being an object map that has not moved as one body since it was made "
        "(it may still hold several objects) ...",
    )
    push_whole: bool = bounded(
        True,
        doc="'singulate': a hypothesis of several object proposals is pushed whole too, not "
        "only one proposal at a time (the proposals may be one object's parts, a duck's head "
        "and body, each of which pushed alone runs into the others).",
    )
    whole_push_penalty: float = bounded(
        2.0,
        0.0,
        100.0,
        doc="'singulate': ... such a whole push ranks this much below the same push of one "
        "proposal (it moves them together and singulates nothing unless they are one "
        "object): in a tight cluster the proposals pushed alone come first, and a duck's "
        "blocked ones (into each other) come last.",
    )
    fruitless_push_weight: float = bounded(
        1.0,
        0.0,
        100.0,
        doc="... less this for each push of a cluster of the static map, at that place, that "
        "split nothing off (the next frame made no map; a keypoint-poor object that moved "
        "less than its size is not told from the table by depth) ...",
    )
    ineffective_push_weight: float = bounded(
        1.0,
        0.0,
        100.0,
        doc="... less this for each push of an object map that moved nothing (its centroid "
        "moved less than moved_m: where its model stands the hand met nothing, or only "
        "neighbours that held it; cluster_four seed 4 pushed a tin's map 35 times, each "
        "time from another side of a stale part of its model) ...",
    )
    neighbour_weight: float = bounded(
        0.5,
        0.0,
        100.0,
        doc="... and for each other hypothesis it touches.",
    )
    free_space_weight: float = bounded(
        0.5,
        0.0,
        100.0,
        doc="'singulate': how much a candidate gains for the free space ahead of what it "
        "moves (its share of free_space_horizon_m).",
    )
    potential_weight: float = bounded(
        2.0,
        0.0,
        100.0,
        doc="'singulate': how much a candidate gains for pushing along the potential field's "
        "direction (away from every other object and the table's edge; times the cosine of "
        "the angle between them).",
    )
    own_candidates_first: int = bounded(
        25,
        0,
        10000,
        doc="'singulate': this many of its own push candidates are planned first, then the "
        "paper's (the potential field, angles drawn around it), then the rest of its own.",
    )
    push_distance_m: float = bounded(0.08, 0.01, 0.5, doc="How far a push moves its target (m).")
    directions: int = bounded(
        16,
        4,
        360,
        doc="Push directions the 'singulate' policy weighs around a target (evenly spaced).",
    )
    free_space_horizon_m: float = bounded(
        0.25,
        0.01,
        2.0,
        doc="'singulate': free space along a direction is measured up to this far (m).",
    )
    neighbour_clearance_m: float = bounded(
        0.02,
        0.0,
        0.5,
        doc="'singulate': a push whose target would pass within this of another hypothesis "
        "along its path is never chosen first (m).",
    )
    shear_tolerance_m: float = bounded(
        0.005,
        0.0,
        0.1,
        doc="'singulate': a neighbour within this of the pushed part's sides (across the "
        "push) is slid past, not in its path (m).",
    )
    min_push_distance_m: float = bounded(
        0.03,
        0.0,
        0.5,
        doc="'singulate': a push is shortened to the free space ahead of what it moves; one "
        "with less free space than this keeps the full push distance and ranks last: a last "
        "resort, into what stands in its way (m).",
    )
    hand_length_m: float = bounded(
        0.13,
        0.01,
        0.5,
        doc="'singulate': the hand's footprint pointing down (the Fetch's palm, 13 by 7 cm), "
        "which must fit behind what a push moves, clear of every other point, for a "
        "candidate to rank high (m) ...",
    )
    hand_width_m: float = bounded(0.07, 0.01, 0.5, doc="... and its other side (m).")
    footprint_cell_m: float = bounded(
        0.01,
        0.001,
        0.1,
        doc="'singulate': the hypotheses' footprints are weighed on a grid this fine (m).",
    )
    end_gap_m: float = bounded(
        0.05,
        0.001,
        1.0,
        doc="'singulate': a push ranks higher the farther (up to this) what it moves ends "
        "from every other hypothesis (m).",
    )
    corridor_half_width_m: float = bounded(
        0.05,
        0.0,
        0.5,
        doc="'singulate': a push ranks lower when another hypothesis stands within this of "
        "the hand's line, beside the path (the wrist's 4.5 cm radius and a margin; m).",
    )
    lateral_step_m: float = bounded(
        0.015,
        0.0,
        0.2,
        doc="'singulate': the hand also pushes this far to either side of the part's middle (m).",
    )
    max_reach_m: float = bounded(
        0.95,
        0.1,
        3.0,
        doc="'singulate': a candidate whose hand starts farther than this from the arm's "
        "first joint ranks last (the Fetch's hand at push height, tilted as the planner "
        "may, reaches about 0.93 m from shoulder_pan_joint; measured with its planner).",
    )
    comfortable_reach_m: float = bounded(
        0.85,
        0.1,
        3.0,
        doc="'singulate': a candidate whose part ends farther than this from the arm's first "
        "joint ranks lower ...",
    )
    reach_weight: float = bounded(
        10.0,
        0.0,
        1000.0,
        doc="... by this much per metre beyond it (an object pushed out of easy reach can "
        "be neither pushed back nor grasped).",
    )
    moved_m: float = bounded(
        0.02,
        0.0,
        0.5,
        doc="'singulate': a push after which its hypothesis' centroid moved less than this "
        "moved nothing; pushes like it rank last (m).",
    )
    unreachable_radius_m: float = bounded(
        0.03,
        0.0,
        1.0,
        doc="'singulate': a push whose hand starts within this of one the planner found out "
        "of reach (m) ...",
    )
    unreachable_angle_rad: float = bounded(
        0.5, 0.0, 3.2, doc="... in a direction within this of it ranks last (rad)."
    )
    rotation_rad: float = bounded(
        0.26,
        0.0,
        1.0,
        doc="'singulate': the small turn about the target (the paper's option) added to "
        "pushes of a singulated map whose model needs more sides (rad).",
    )
    proposal_cell_m: float = bounded(
        0.01,
        0.001,
        0.05,
        doc="Object proposals inside a hypothesis (gtsam_ip.interaction.proposals): the top "
        "view's grid (m) ...",
    )
    proposal_min_separation_m: float = bounded(
        0.03, 0.0, 0.5, doc="... two objects' centres at least this far apart (m) ..."
    )
    proposal_min_radius_m: float = bounded(
        0.015,
        0.0,
        0.5,
        doc="... an object's centre at least this far inside the footprint (m) ...",
    )
    proposal_neck_ratio: float = bounded(
        0.75,
        0.0,
        1.0,
        doc="... two objects of one height meet at a neck narrower than this share of the "
        "smaller one's depth (else one object) ...",
    )
    proposal_height_step_m: float = bounded(
        0.015,
        0.0,
        1.0,
        doc="... tops this much higher or lower than a region's first cell are another "
        "object's (m) ...",
    )
    proposal_min_area_m2: float = bounded(
        0.0015, 0.0, 1.0, doc="... and an object's footprint at least this large (m^2)."
    )
    grasp: GraspConfig = field(default_factory=GraspConfig)


def load_interaction_config(
    path: str | Path | None = None, max_pushes: int | None = None
) -> InteractionConfig:
    """The closed loop's configuration in a YAML file (keys left out keep their defaults),
    with ``max_pushes`` over the file's. Errors are one-line ConfigErrors naming the file
    and the key."""
    cfg = (
        InteractionConfig()
        if path is None
        else InteractionConfig.from_dict(load_yaml_mapping(path), where=str(Path(path)))
    )
    if max_pushes is not None:
        cfg = dataclasses.replace(cfg, max_pushes=int(max_pushes))
    return cfg
