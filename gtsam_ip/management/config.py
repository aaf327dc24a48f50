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
    split_confidence: float = bounded(
        0.999,
        0.0,
        0.999999,
        doc="A group of matched segments splits off only when its own motion differs from the "
        "map's significantly: the chi-square statistic of the two registrations' difference "
        "against both poses' marginal covariances (GTSAM; scaled by the observations' "
        "a-posteriori variance factor) exceeds this quantile of chi-square with 6 degrees "
        "of freedom (0: no test).",
    )
    split_confirm_margin: float = bounded(
        0.1,
        0.0,
        1.0,
        doc="... and the depth evidence confirms it (with management.evidence): the group's "
        "pixels agree with the map's latest frame better at the group's own motion than at "
        "the map's by at least this share.",
    )
    split_uninformed_by_significance: bool = bounded(
        True,
        doc="A group the map's latest frame tells too little about at the map's motion "
        "(fewer than evidence_min_pixels: the part was not in that frame's segments of the "
        "map, as when the contamination guard held the map back while its parts drifted "
        "apart) splits on the significance test alone, the paper's rule. False: it does not "
        "split.",
    )
    split_confirm_intensity_ratio: float = bounded(
        0.7,
        0.0,
        1.0,
        doc="... or, agreeing as well in depth (within split_confirm_margin: a plane sliding "
        "along itself), its pixels' intensity differs from the latest frame's (median "
        "absolute difference) at the group's own motion by at most this ratio of the "
        "difference at the map's motion.",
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

    # --- motion evidence from depth (evidence.py)
    evidence: bool = bounded(
        True,
        doc="Judge segments by depth too: each map's latest frame (the dense stage's "
        "reference) against the current frame at the map's pose. A segment that moved is not "
        "static whether or not it has keypoints: keypoint-poor segments (fewer than "
        "frontend.min_segment_measurements) are registered to a map or start one of their "
        "own by it, a split needs its confirmation, and a novel segment in space the static "
        "map saw differently starts a map of its own. Needs registration.dense_refine (the "
        "references); false: keypoint evidence alone, the paper's classification.",
    )
    evidence_depth_m: float = bounded(
        0.02,
        0.0,
        1.0,
        doc="Depth gate (m) of the evidence: two depths along a ray agree within this, or "
        "within evidence_depth_sigmas depth-noise sigmas if more.",
    )
    evidence_depth_sigmas: float = bounded(
        4.0, 0.0, 100.0, doc="... in sigmas of the front end's depth noise model at both depths."
    )
    evidence_window_px: int = bounded(
        2,
        0,
        16,
        doc="A depth is compared with the nearest and farthest depth in a window of this "
        "radius (pixels of the dense stage's image, 2: 4 full-resolution pixels), so that a "
        "pixel or two of misregistration on a slanted surface is not change. With 1, the "
        "real TUM fr1_rpy piece showed a 4 cm depth disagreement on a floor seen at a grazing "
        "angle between consecutive frames.",
    )
    evidence_sample_step: int = bounded(
        3,
        1,
        16,
        doc="The evidence samples every this many pixels of the dense stage's image (3: 107 x "
        "80 samples of a 640 x 480 frame; 2 gave the same discoveries on every shipped push "
        "scene and the same maps on the real pieces, at twice the samples).",
    )
    evidence_min_pixels: int = bounded(
        600,
        0,
        10_000_000,
        doc="A segment is judged by depth only when the map could tell about at least this "
        "many of its full-resolution pixels (each sample stands for (stride x step)^2); "
        "smaller slivers at image borders and depth edges say nothing reliable.",
    )
    evidence_min_agreement: float = bounded(
        0.8,
        0.0,
        1.0,
        doc="A map's evidence counts on a frame only when at least this share of all it could "
        "tell agrees: a wrong pose (a frame the map lost) makes everything disagree, a push "
        "moves a minority of the scene.",
    )
    pose_check_agreement: float = bounded(
        0.5,
        0.0,
        1.0,
        doc="A map's pose of a frame at which less than this share of what its latest frame "
        "can tell agrees is a failed registration (the frame then tries to recover): a wrong "
        "consensus, e.g. planes alone fitted the wrong way. On the shipped push scenes the "
        "static map's agreement after a push is 0.85-0.99; on the real TUM pieces a pose 40 "
        "degrees off had far less.",
    )
    evidence_pose_margin: float = bounded(
        0.05,
        0.0,
        1.0,
        doc="When the sparse pose and the dense step's (from the constant-velocity guess) "
        "disagree and the dense alignment cannot start from the sparse pose, the dense "
        "step's pose is taken (with the frame's inliers at it) when the map's latest frame "
        "agrees with it better by at least this share. Real TUM fr1_rpy (fast part): five "
        "sparse poses 6-8 cm off had agreement 0.55-0.72, the dense step's 0.94-0.99.",
    )
    change_fraction: float = bounded(
        0.3,
        0.0,
        1.0,
        doc="A segment changed for a map when at least this share of what the map could tell "
        "about it disagrees (space the map saw free now occupied, or a surface it saw gone). "
        "Measured: pybullet's duck pushed 6 cm 0.63; static segments of the real TUM pieces "
        "(30 and 10 Hz) below 0.2 wherever the pose was right.",
    )
    still_camera_m: float = bounded(
        0.005,
        0.0,
        1.0,
        doc="Where the camera's pose is estimated (no kinematics), evidence that assumes an "
        "exact pose counts only between frames the camera moved less than this (m) ...",
    )
    still_camera_rad: float = bounded(
        0.01,
        0.0,
        3.1416,
        doc="... and turned less than this (rad): new maps from depth change, and the "
        "split's confirmation by intensity. A moving real camera blurs and shears (rolling "
        "shutter) its colour images and its pose errs by centimetres now and then: on TUM "
        "fr1_rpy's fast part a static segment's intensities fitted its own, 6 degrees wrong, "
        "motion better than the camera's, and at 10 Hz depth edges showed 'revealed' "
        "surfaces. Pushes are watched by a still (or kinematically known) camera.",
    )
    own_map_fraction: float = bounded(
        0.5,
        0.0,
        1.0,
        doc="A novel segment starts a map of its own when at least this share of what the "
        "static map could tell about it changed: space it saw free is now occupied (an "
        "object moved in) or a surface it saw is gone (an object revealed; a pushed object "
        "shows both). Measured on the shipped push scenes: 0.6-0.9 for pushed keypoint-poor "
        "objects.",
    )
    own_map_min_pixels: int = bounded(
        1500,
        0,
        10_000_000,
        doc="... the static map could tell about at least this many of its full-resolution "
        "pixels, and about at least dense_min_coverage of them.",
    )
    contamination_coverage_ratio: float = bounded(
        0.5,
        0.0,
        1.0,
        doc="A segment two maps claim (the contamination guard's conditions: by keypoints, "
        "or a keypoint-poor segment registered by depth) goes to the one whose latest frame "
        "saw most of it where it is now (depth agreeing; at least dense_min_coverage of it); "
        "a map that saw at most this ratio of that gives it up (identical objects' shared "
        "descriptors, an object's landmarks left in the static map).",
    )
    duplicate_claims_to_senior: bool = bounded(
        True,
        doc="A segment two object maps claim where both saw its surface where it is now "
        "(depth agreeing on at least duplicate_min_agreement of it) and whose models overlap "
        "(duplicate_overlap_m), two maps of one object (as when a map lost its object for a "
        "frame and the object started a map of its own), goes to the one with more "
        "keyframes, then the older; the other gives it up. False: "
        "the contamination guard holds both back on every frame, and neither keyframes, "
        "splits or is grasped again.",
    )
    duplicate_min_agreement: float = bounded(
        0.8,
        0.0,
        1.0,
        doc="... the share of the segment where each of them saw its surface where it is now "
        "(two touching objects in one segment agree about half each; two maps of one box, "
        "0.87-0.88 on revealed_object seed 3).",
    )
    duplicate_overlap_m: float = bounded(
        0.01,
        0.0,
        0.2,
        doc="... and whose models stand in one place: at least duplicate_min_overlap of the "
        "smaller model's points within this distance (m) of the other's, at their poses of "
        "the frame (two touching objects in one segment, each at rest, agree on all of it "
        "by depth, but their models meet only where they touch).",
    )
    duplicate_min_overlap: float = bounded(0.5, 0.0, 1.0, doc="... (see duplicate_overlap_m).")
    divide_shared_segments: bool = bounded(
        True,
        doc="A cluster segment that several maps register (touching objects the depth "
        "segmentation shows as one) is divided between them, each pixel, keypoint and cloud "
        "point going to the map whose model at its pose of the frame is nearest, before the "
        "contamination guard looks (divide.py). False: the paper's guard alone, which holds "
        "both maps back (no keyframe, no split) while their objects touch.",
    )
    divide_moved_segments: bool = bounded(
        True,
        doc="A cluster segment a map matched, whose keypoints not explained by the map's "
        "motion register with a motion of their own while the segment's pixels as a whole "
        "do not confirm it (a pushed object and a neighbour it touches that held still, one "
        "depth segment), is divided by motion before the split: each pixel goes to the "
        "motion that explains its depth (where both do, its intensity) against the map's "
        "latest frame (divide.py), and the moved part, registered alone, must pass the "
        "split's tests. Only where the camera held still. False: the segment is judged "
        "whole, and neither part splits off.",
    )
    divide_min_part_fraction: float = bounded(
        0.1,
        0.0,
        0.5,
        doc="... only when every map's part holds at least this share of the segment's "
        "pixels with depth (a smaller part is the models' overlap at their borders, not an "
        "object).",
    )
    divide_max_distance_m: float = bounded(
        0.015,
        0.0,
        1.0,
        doc="... and its points farther than this from every map's model make a part of "
        "their own when some map's descriptors match more than matched_threshold of its "
        "keypoints (a piece of that map that stayed behind against a neighbour: its map "
        "splits it off); otherwise they go to the nearest model.",
    )
    dense_registered_fraction: float = bounded(
        0.85,
        0.0,
        1.0,
        doc="A keypoint-poor segment is registered to a map by depth when at least this share "
        "of what the map could tell about it agrees ...",
    )
    dense_min_coverage: float = bounded(
        0.5, 0.0, 1.0, doc="... and the map could tell about at least this share of its pixels."
    )
    stationary_segments_register: bool = bounded(
        True,
        doc="A segment an object map matched but did not register (fewer than "
        "registered_ratio of its matches inliers), whose own motion the split's depth test "
        "rejected, is registered to the map when no test would have confirmed that motion "
        "even with the camera held still: its depth at the map's pose agrees on "
        "dense_registered_fraction of what the map could tell, at least as well as at its "
        "own motion, and its intensities fit its own motion no better than "
        "split_confirm_intensity_ratio of the map's; and one whose keypoints found no "
        "motion of their own when its depth agrees with the map's latest frame at the "
        "map's pose (dense_registered_fraction, dense_min_coverage). Unless another map "
        "registered it. "
        "The map's pose explains its pixels; its other keypoints matched a self-similar "
        "texture a tile off. (The static map's segments are not: a segment no map holds is "
        "one of the static map's clusters all the same.) False: it stays matched, held by "
        "no map (the paper's Algorithm 1).",
    )
    depth_relocalise: bool = bounded(
        True,
        doc="An object map that neither its keypoints nor the dense step (from rest) track on "
        "a frame, its object pushed away, is looked for by depth: its latest frame's points "
        "aligned by ICP onto a segment near where it was (registration/depth_relocalise.py), "
        "kept when the map's evidence then agrees (depth_relocalise_agreement). Like the "
        "dense step's rescue, it records the frame and keeps the segment; it adds no keyframe.",
    )
    depth_relocalise_radius_m: float = bounded(
        0.2,
        0.0,
        2.0,
        doc="... segments whose centroid is within this of the object's at rest are tried "
        "(a push moves it about push_distance_m) ...",
    )
    depth_relocalise_candidates: int = bounded(
        3, 1, 100, doc="... at most this many, the nearest first ..."
    )
    depth_relocalise_coarse_m: float = bounded(
        0.03,
        0.001,
        0.5,
        doc="... aligned by point-to-plane ICP at this correspondence distance (m), then ...",
    )
    depth_relocalise_fine_m: float = bounded(0.01, 0.001, 0.5, doc="... at this one (m) ...")
    depth_relocalise_fitness: float = bounded(
        0.6,
        0.0,
        1.0,
        doc="... kept when at least this share of the object's points finds a correspondence "
        "at the fine distance ...",
    )
    depth_relocalise_coverage: float = bounded(
        0.6,
        0.0,
        1.0,
        doc="... and at least this share of the segment's finds one among them (the segment "
        "is the object, not a larger one it fits into) ...",
    )
    depth_relocalise_agreement: float = bounded(
        0.8,
        0.0,
        1.0,
        doc="... and at least this share of what the map's latest frame can tell about the "
        "frame at the new pose agrees.",
    )
    depth_relocalise_voxel_m: float = bounded(
        0.005, 0.0, 0.1, doc="Both clouds are thinned to voxels of this size for the ICP (m)."
    )

    # --- the robot's kinematics (frames with T_base_cam)
    kinematic_prior: bool = bounded(
        True,
        doc="Frames that carry the camera's pose in the robot's base frame (RGBDFrame."
        "T_base_cam: a bag's /tf, a closed loop's measured joints) give the static map a "
        "prior on their pose: T_map_base @ T_base_cam, the base standing still where the "
        "static map first saw it through the kinematics. Registration considers only poses "
        "within its gate (a pose the recovery or the dense stage finds outside it gives way "
        "too), so the static map cannot follow a pushed object while the head is still and "
        "follows the head when it moves; a frame nothing registers is tracked on the prior "
        "alone. Frames without robot state are registered as before.",
    )
    kinematic_sigma_m: float = bounded(
        0.002,
        1e-6,
        1.0,
        doc="Uncertainty (m) of the kinematic prior's position: the joints' encoders and the "
        "head camera's calibration (2 mrad at 1 m is 2 mm) ...",
    )
    kinematic_sigma_rad: float = bounded(0.002, 1e-6, 1.0, doc="... and of its orientation (rad).")
    kinematic_gate_sigmas: float = bounded(
        5.0,
        0.0,
        1000.0,
        doc="Registration of the static map considers poses within this many sigmas of the "
        "kinematic prior (5: 1 cm, 0.6 degrees), in translation and in rotation.",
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
