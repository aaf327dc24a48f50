"""Configuration of an object map: keyframe policy, noise models, optimiser, model building.

Defaults are the paper's numbers where it gives one (keyframe thresholds); the sensor
noise defaults are the PrimeSense axial model of Nguyen et al. (3DIMPVT 2012),
``sigma_z(z) = 1.2 mm + 1.9 mm/m^2 * (z - 0.4 m)^2``.
"""

from __future__ import annotations

from dataclasses import dataclass

from gtsam_ip.config import ConfigSection, bounded
from gtsam_ip.errors import ConfigError


@dataclass(frozen=True)
class MapConfig(ConfigSection):
    """Settings of one :class:`~gtsam_ip.mapping.object_map.ObjectMap`."""

    # Keyframe policy (method.md: 5 cm or 0.087 rad from the latest keyframe).
    keyframe_translation_m: float = bounded(
        0.05, 0.0, 10.0, doc="a registered frame is a keyframe beyond this translation (m)"
    )
    keyframe_rotation_rad: float = bounded(
        0.087, 0.0, 3.1416, doc="... or beyond this rotation (rad) from the latest keyframe"
    )

    keyframe_reference: str = bounded(
        "nearest",
        choices=("nearest", "latest"),
        doc="The keyframes a frame is compared with: 'latest' (the paper: a keyframe when the "
        "pose differs from the latest keyframe by the thresholds) or 'nearest' (... from every "
        "keyframe: a frame near any keyframe adds nothing, so a bounded scene seen again and "
        "again keeps a bounded graph; docs/benchmarks.md, long runs).",
    )

    # Point noise: pixel noise on (u, v) and the depth model sigma_z(z) = a + b (z - z0)^2.
    pixel_sigma_px: float = bounded(1.0, 1e-3, 100.0, doc="keypoint location sigma (px)")
    depth_sigma_a_m: float = bounded(0.0012, 1e-6, 1.0, doc="depth sigma at z0 (m)")
    depth_sigma_b_per_m: float = bounded(
        0.0019, 0.0, 1.0, doc="quadratic growth of the depth sigma (m per m^2)"
    )
    depth_sigma_z0_m: float = bounded(0.4, 0.0, 10.0, doc="depth of the smallest sigma (m)")
    virtual_baseline_m: float = bounded(
        0.075,
        1e-3,
        1.0,
        doc="baseline of the virtual stereo measurement (m); first-order "
        "results do not depend on it",
    )
    min_point_depth_m: float = bounded(0.1, 0.01, 100.0, doc="points nearer are not mapped")
    max_point_depth_m: float = bounded(8.0, 0.1, 1000.0, doc="points farther are not mapped")
    huber_k: float = bounded(
        2.796,
        0.0,
        100.0,
        doc="Huber threshold on the whitened point residual "
        "(sqrt of chi2(3 dof, 95%) = 2.796, as ORB-SLAM2); 0 disables the robust kernel",
    )

    # Planes: OrientedPlane3Factor sigmas and the gate applied to every plane observation.
    plane_sigma_normal_rad: float = bounded(
        0.002, 1e-6, 1.0, doc="plane normal sigma (rad): a plane fit to thousands of pixels"
    )
    plane_sigma_distance_m: float = bounded(0.001, 1e-6, 1.0, doc="plane offset sigma (m)")
    plane_gate_angle_rad: float = bounded(
        0.1,
        0.0,
        3.1416,
        doc="reject a plane observation whose normal is farther (rad) from "
        "the landmark predicted at the current estimate",
    )
    plane_gate_distance_m: float = bounded(
        0.03, 0.0, 10.0, doc="... or whose offset differs by more than this (m)"
    )
    plane_points_per_observation: int = bounded(
        500, 0, 1_000_000, doc="inlier points kept per plane observation (evenly strided)"
    )

    # Gauge: prior on the first keyframe pose (identity).
    first_pose_prior_sigma: float = bounded(
        1e-6, 1e-12, 1.0, doc="sigma of the prior on X(0), rad and m"
    )
    min_reobservations: int = bounded(
        3,
        0,
        1000,
        doc="a keyframe re-observing fewer map primitives (points + planes) gets a "
        "weak prior at its registered pose (3 is registration's minimal set)",
    )
    weak_pose_prior_sigma: float = bounded(
        0.05, 1e-6, 100.0, doc="sigma (rad and m) of that fallback prior"
    )

    # Descriptors kept per point landmark.
    max_descriptors_per_landmark: int = bounded(8, 1, 1000, doc="cap on a landmark's descriptors")
    descriptor_policy: str = bounded(
        "diverse",
        choices=("diverse", "recent"),
        doc="when full: 'diverse' drops the older member of the closest descriptor pair, "
        "'recent' drops the oldest",
    )

    # Optimiser.
    optimizer: str = bounded(
        "isam2",
        choices=("lm", "isam2"),
        doc="Incremental ISAM2 (keyframe poses in one constrained group) or batch LM after each "
        "keyframe. ISAM2 was both faster (300 frames: 39 s against 67 s) and as accurate or "
        "more on the moving-camera sequences (docs/benchmarks.md).",
    )
    lm_max_iterations: int = bounded(100, 1, 10_000, doc="LM iteration cap")
    lm_relative_error_tol: float = bounded(1e-6, 0.0, 1.0, doc="LM relative error decrease stop")
    lm_absolute_error_tol: float = bounded(1e-9, 0.0, 1e6, doc="LM absolute error decrease stop")
    isam2_relinearize_threshold: float = bounded(
        0.001,
        0.0,
        10.0,
        doc="ISAM2 relinearisation threshold (rad, m). At the often used 0.01, "
        "deltas of 1-9 mm were never relinearised and landmarks ended up to 2 mm from "
        "batch LM, at 0.001 within 0.3 mm, for about 1.5x the time",
    )
    isam2_relinearize_skip: int = bounded(1, 1, 100, doc="ISAM2 relinearize every n updates")
    isam2_max_extra_updates: int = bounded(
        10,
        0,
        1000,
        doc="cap on the empty ISAM2 updates run after each one while a delta "
        "still exceeds the relinearisation threshold",
    )

    # Model (reconstruction) of the map.
    model_voxel_m: float = bounded(
        0.003, 0.0, 1.0, doc="voxel of model_points() and model.ply (m); 0 keeps all"
    )
    carve_models: bool = bounded(
        True,
        doc="After each frame, an object map that holds segments of it drops the points of its "
        "keyframes' segment clouds that the frame sees through at the map's pose (free "
        "space: the measured depth lies beyond the point all around, carve_window_px, by "
        "more than carve_margin_m). A keyframe's cloud holds what the segment held then, a "
        "neighbour touching the object included, which a later push moved away. Points the "
        "frame cannot see (behind the object, out of view, no depth) stay. The static map "
        "is not carved, nor the TSDF mesh (made from the keyframes' images).",
    )
    carve_margin_m: float = bounded(
        0.02, 0.0, 1.0, doc="... how far beyond a point the depth must lie (m) ..."
    )
    carve_window_px: int = bounded(
        4,
        0,
        50,
        doc="... in every pixel within this many pixels of its projection (a few mm of pose "
        "error puts a silhouette's points on the background behind it) ...",
    )
    carve_max_fraction: float = bounded(
        0.5,
        0.0,
        1.0,
        doc="... and a frame that would drop more than this share of a map's points drops "
        "none (its pose is then the likelier error).",
    )
    keep_keyframe_images: bool = bounded(
        False,
        doc="keep each keyframe's RGB and masked depth (needed by tsdf_mesh); `run` then also "
        "writes the TSDF mesh model_mesh.ply",
    )
    tsdf_voxel_m: float = bounded(0.004, 1e-4, 1.0, doc="TSDF voxel length (m)")
    tsdf_trunc_m: float = bounded(0.02, 1e-4, 1.0, doc="TSDF truncation distance (m)")
    tsdf_depth_max_m: float = bounded(3.0, 0.1, 100.0, doc="depths beyond are not integrated")
    tsdf_max_resolution: int = bounded(
        256, 8, 1024, doc="voxels per side of the TSDF cube at most (the voxel grows to fit)"
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.min_point_depth_m >= self.max_point_depth_m:
            raise ConfigError(
                f"MapConfig.min_point_depth_m = {self.min_point_depth_m} is not below "
                f"max_point_depth_m = {self.max_point_depth_m}"
            )
