"""Configuration of the per-frame front end (SIFT points, planes, depth segmentation)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gtsam_ip.config import ConfigSection, FieldValueError, bounded
from gtsam_ip.depth_model import axial_sigma_m


@dataclass(frozen=True)
class FrontendConfig(ConfigSection):
    """Thresholds of :class:`gtsam_ip.frontend.extractor.FrontEnd`; lengths in metres.

    Pixel counts (``min_cluster_pixels``) are full-resolution pixels whatever the strides.
    """

    # --- depth ---
    depth_min_m: float = bounded(0.1, 0.0, 100.0, doc="Nearer depth is treated as invalid.")
    depth_max_m: float = bounded(6.0, 0.01, 100.0, doc="Farther depth is treated as invalid.")

    # --- SIFT point measurements ---
    max_keypoints: int = bounded(
        1000, 1, 100_000, doc="SIFT keypoints kept per frame (strongest response first)."
    )
    sift_octave_layers: int = bounded(3, 1, 10, doc="SIFT layers per octave (Lowe: 3).")
    sift_contrast_threshold: float = bounded(
        0.04, 0.0, 1.0, doc="SIFT contrast threshold (OpenCV's default; divided by the layers)."
    )
    sift_edge_threshold: float = bounded(10.0, 1.0, 100.0, doc="SIFT edge-response threshold.")
    sift_sigma: float = bounded(1.6, 0.5, 5.0, doc="SIFT Gaussian sigma at octave 0.")
    depth_edge_m: float = bounded(
        0.03,
        0.0,
        10.0,
        doc="A keypoint is dropped when max - min valid depth in its 3x3 neighbourhood exceeds "
        "this, or depth_edge_sigmas depth-noise sigmas at its depth if more (it sits on a "
        "depth discontinuity); 0 disables the test. The same bound keeps other surfaces out "
        "of the keypoint depth fit.",
    )
    depth_edge_sigmas: float = bounded(
        0.0,
        0.0,
        100.0,
        doc="... in sigmas of the depth noise model below (Kinect-class noise: 4 sigma is "
        "5.5 cm at 3 m, 10 cm at 4 m). 0 (default) keeps the fixed bound: 2-4 sigma made "
        "frame-to-frame drift worse on TUM fr1_rpy (4.9 -> 6.3-6.5 mm) and on the room scene "
        "(1.30 -> 1.33 mm); see docs/design.md.",
    )
    keypoint_depth_window: int = bounded(
        5,
        1,
        15,
        doc="Odd window (pixels) of the local fit giving a keypoint's depth: inverse depth is "
        "affine in the pixel coordinates on a plane, so a least-squares fit over the window's "
        "valid pixels, evaluated at the sub-pixel keypoint, averages the per-pixel sensor "
        "noise; 1 takes the nearest pixel's depth.",
    )
    opencv_threads: int = bounded(
        0,
        -1,
        256,
        doc="OpenCV threads, set process-wide when a FrontEnd is built: 0 = one per CPU core, "
        "n > 0 = n, -1 = leave OpenCV's setting alone. On 2 cores one per core was fastest "
        "(SIFT ~40% faster than with 1 thread) even with the geometry running beside SIFT.",
    )
    threaded: bool = bounded(True, doc="Run SIFT in a worker thread beside the depth geometry.")

    # --- planes ---
    max_planes: int = bounded(3, 0, 10, doc="Dominant planes extracted per frame.")
    plane_stride: int = bounded(4, 1, 32, doc="Pixel stride of the cloud the plane RANSAC samples.")
    plane_iterations: int = bounded(256, 1, 100_000, doc="RANSAC hypotheses per plane.")
    plane_score_points: int = bounded(
        1500, 10, 1_000_000, doc="Random subset of the RANSAC cloud hypotheses are scored on."
    )
    plane_sample_radius_px: int = bounded(
        64,
        4,
        2000,
        doc="The 2nd and 3rd points of a hypothesis lie within this many pixels of the 1st "
        "(local samples hit one plane far more often than global ones).",
    )
    plane_distance_m: float = bounded(
        0.008, 0.0005, 1.0, doc="Plane inlier distance at zero depth (the constant term)."
    )
    plane_distance_per_m2: float = bounded(
        0.004,
        0.0,
        1.0,
        doc="Depth-squared term of the inlier distance: thr(z) = plane_distance_m + this * z^2 "
        "(structured-light noise grows with depth^2); 1.2 cm at 1 m by default.",
    )
    plane_min_inlier_fraction: float = bounded(
        0.05, 0.0, 1.0, doc="A plane needs at least this fraction of the valid depth pixels."
    )
    plane_min_area_m2: float = bounded(
        0.1,
        0.0,
        100.0,
        doc="A plane needs at least this much inlier surface area, so that the faces of "
        "tabletop objects stay clusters and only tables and walls become planes.",
    )
    plane_refine_iterations: int = bounded(
        2, 0, 20, doc="Least-squares re-fits on the inliers after RANSAC (each re-selects them)."
    )
    plane_max_points: int = bounded(
        500, 0, 1_000_000, doc="Cap on PlaneMeasurement.points_cam (a random inlier subsample)."
    )

    # --- segmentation ---
    segmentation_stride: int = bounded(
        2, 1, 16, doc="Pixel stride of the organized cloud for plane labelling and clustering."
    )
    cluster_distance_m: float = bounded(
        0.02,
        0.0001,
        1.0,
        doc="Neighbouring pixels closer than this in 3D join one cluster, or, if more, "
        "cluster_spacing_factor times their spacing on the surface plus cluster_noise_sigmas "
        "depth-noise sigmas at their depth (so that far surfaces stay whole: at 1 m the 2 cm "
        "hold; at 3 m a 2 x 2 px stride spaces cells 2.2 cm apart).",
    )
    cluster_spacing_factor: float = bounded(
        0.0,
        0.0,
        100.0,
        doc="... the factor on the cells' spacing (z x stride / fx); 0 (default) keeps the "
        "fixed distance. Measured with 2 (and cluster_noise_sigmas 3): with open3d's hybrid "
        "dense stage, a room at 2-3 m 1.30 mm / 0.040 deg frame to frame against 1.37 / "
        "0.049 and TUM fr1_rpy 4.89 / 0.269 against 4.70 / 0.291 at +6-13 ms per frame; with "
        "photo_plane the room 0.178 mm / 0.0051 deg against 0.176 / 0.0050 (docs/design.md).",
    )
    cluster_noise_sigmas: float = bounded(
        0.0, 0.0, 100.0, doc="... and the factor on the depth noise sigma (default 0)."
    )
    min_cluster_pixels: int = bounded(
        100, 0, 10_000_000, doc="Clusters of fewer full-resolution pixels are dropped (label -1)."
    )
    min_segment_measurements: int = bounded(
        20, 0, 100_000, doc="Segments with fewer measurements are ignored (paper: |S^j| < 20)."
    )
    cloud_stride: int = bounded(
        3,
        1,
        64,
        doc="Pixel stride of the coloured per-segment clouds (segment_clouds): 5 mm spacing "
        "at 1 m, about the voxel size the maps downsample their unions to.",
    )

    # --- the sensor's depth noise, for the depth-dependent thresholds above
    depth_noise_a_m: float = bounded(
        0.0012, 0.0, 1.0, doc="Axial depth noise sigma(z) = a + b (z - z0)^2: a (m)."
    )
    depth_noise_b_per_m: float = bounded(0.0019, 0.0, 1.0, doc="... b (m per m^2).")
    depth_noise_z0_m: float = bounded(0.4, 0.0, 10.0, doc="... z0 (m) (Nguyen et al. 2012).")

    seed: int = bounded(0, 0, 2**63 - 1, doc="Seed of the plane RANSAC (re-seeded per frame).")

    def depth_sigma_m(self, z):
        """The sensor's axial depth noise at depth ``z`` (m); ``z`` may be an array."""
        return axial_sigma_m(
            z, self.depth_noise_a_m, self.depth_noise_b_per_m, self.depth_noise_z0_m
        )

    def edge_threshold_m(self, z):
        """The depth-discontinuity threshold at depth ``z`` (``depth_edge_m`` and ``_sigmas``)."""
        if self.depth_edge_m <= 0:
            return np.zeros(np.shape(z))
        return np.maximum(self.depth_edge_m, self.depth_edge_sigmas * self.depth_sigma_m(z))

    def cluster_threshold_m(self, z, stride: int, fx: float):
        """The cluster linking distance at depth ``z`` for cells ``stride`` pixels apart (a
        number when it does not scale with depth)."""
        if self.cluster_spacing_factor <= 0 and self.cluster_noise_sigmas <= 0:
            return self.cluster_distance_m
        spacing = np.abs(z) * stride / fx
        return np.fmax(
            self.cluster_distance_m,
            self.cluster_spacing_factor * spacing
            + self.cluster_noise_sigmas * self.depth_sigma_m(np.abs(z)),
        )

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.depth_min_m >= self.depth_max_m:
            raise FieldValueError(
                "FrontendConfig",
                "depth_min_m",
                f"= {self.depth_min_m} must be below depth_max_m = {self.depth_max_m}",
            )
