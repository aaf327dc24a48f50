"""Euclidean clustering of the organized cloud, segment ids and label upsampling."""

from __future__ import annotations

import numpy as np

from gtsam_ip.frontend.config import FrontendConfig
from gtsam_ip.frontend.planes import fit_planes, label_plane_pixels, organized_cloud
from gtsam_ip.frontend.segmentation import euclidean_clusters, segment_grid, upsample_labels
from gtsam_ip.types import Intrinsics

from .synthetic import Box, render, table_scene

CFG = FrontendConfig()
SMALL = Intrinsics(fx=100.0, fy=100.0, cx=19.5, cy=14.5, width=40, height=30)


def _cloud(depth: np.ndarray) -> np.ndarray:
    return organized_cloud(depth.astype(np.float32), SMALL, 1)


def test_depth_step_splits_and_gentle_slope_joins():
    depth = np.full((30, 40), 1.0)
    depth[:, 20:] = 1.05  # a 5 cm step between columns 19 and 20
    comp = euclidean_clusters(_cloud(depth), np.ones((30, 40), bool), 0.02)
    assert len(np.unique(comp)) == 2
    assert len(np.unique(comp[:, :20])) == 1 and len(np.unique(comp[:, 20:])) == 1
    slope = 1.0 + 0.004 * np.arange(40)[None, :] * np.ones((30, 1))  # 4 mm per pixel
    comp = euclidean_clusters(_cloud(slope), np.ones((30, 40), bool), 0.02)
    assert len(np.unique(comp)) == 1


def test_segment_ids_planes_first_then_clusters_by_size():
    depth = np.full((30, 40), np.nan)
    depth[:, :10] = 2.0  # "plane" cells (labelled by the caller)
    depth[2:6, 12:16] = 1.0  # 16 cells
    depth[10:20, 25:35] = 1.2  # 100 cells
    depth[25:27, 12:13] = 0.8  # 2 cells: below the minimum
    plane_labels = np.full((30, 40), -1)
    plane_labels[:, :10] = 0
    labels = segment_grid(_cloud(depth), plane_labels, 1, 0.02, min_cluster_cells=5)
    assert (labels[:, :10] == 0).all()
    assert (labels[10:20, 25:35] == 1).all()  # the largest cluster comes first
    assert (labels[2:6, 12:16] == 2).all()
    assert (labels[25:27, 12] == -1).all()  # dropped
    assert (labels[np.isnan(depth)] == -1).all()
    assert set(np.unique(labels)) == {-1, 0, 1, 2}


def test_equal_sized_clusters_are_ordered_by_first_pixel():
    depth = np.full((30, 40), np.nan)
    depth[20:24, 2:6] = 1.0  # leftmost, but starts on a later row
    depth[5:9, 30:34] = 1.0  # row 5: comes first
    labels = segment_grid(_cloud(depth), np.full((30, 40), -1), 0, 0.02, 1)
    assert (labels[5:9, 30:34] == 0).all() and (labels[20:24, 2:6] == 1).all()


def test_nothing_valid_gives_no_segments():
    depth = np.full((30, 40), np.nan)
    labels = segment_grid(_cloud(depth), np.full((30, 40), -1), 0, 0.02, 1)
    assert (labels == -1).all()


def test_upsample_labels_takes_the_nearest_cell_at_the_same_depth():
    grid = np.arange(12, dtype=np.int32).reshape(3, 4)
    grid_depth = np.ones((3, 4), np.float32)
    depth = np.ones((6, 8), np.float32)
    depth[5, 7] = np.nan
    depth[3, 3] = 1.5  # on another surface than its nearest cell
    full = upsample_labels(grid, 2, depth, grid_depth, 0.02)
    assert full.shape == (6, 8) and full.dtype == np.int32
    assert full[0, 0] == 0 and full[2, 2] == grid[1, 1] and full[4, 6] == grid[2, 3]
    assert full[1, 1] in (grid[0, 0], grid[0, 1], grid[1, 0], grid[1, 1])
    assert full[5, 7] == -1 and full[3, 3] == -1
    assert full[3, 4] == grid[2, 2]


def _segment_frame(frame, cfg: FrontendConfig = CFG):
    planes = fit_planes(
        organized_cloud(frame.depth, frame.intrinsics, cfg.plane_stride),
        frame.intrinsics,
        cfg,
        np.random.default_rng(0),
    )
    s = cfg.segmentation_stride
    cloud = organized_cloud(frame.depth, frame.intrinsics, s)
    plane_labels = label_plane_pixels(cloud, planes, cfg)
    min_cells = int(np.ceil(cfg.min_cluster_pixels / s**2))
    labels = segment_grid(cloud, plane_labels, len(planes), cfg.cluster_distance_m, min_cells)
    return planes, labels, frame.ground_truth.instance_mask[::s, ::s]


def _clusters_by_size(labels: np.ndarray, num_planes: int) -> list[int]:
    ids, counts = np.unique(labels[labels >= num_planes], return_counts=True)
    return [int(i) for i in ids[np.argsort(-counts)]]


def test_two_separated_boxes_give_two_clusters_and_the_table_plane():
    frame = render(table_scene(floor_z=None), seed=2)
    planes, labels, mask = _segment_frame(frame)
    assert len(planes) == 1
    assert ((labels == 0) == (mask < 0))[np.isfinite(frame.depth[::2, ::2])].mean() > 0.98
    clusters = _clusters_by_size(labels, len(planes))
    assert len(clusters) == 2
    seen = set()
    for c in clusters:
        objects, counts = np.unique(mask[labels == c], return_counts=True)
        assert counts.max() / counts.sum() > 0.98  # one box per cluster
        seen.add(int(objects[np.argmax(counts)]))
        # and most of that box's pixels (its bottom centimetre went to the table)
        assert (labels[mask == objects[np.argmax(counts)]] == c).mean() > 0.85
    assert seen == {0, 1}


def test_touching_boxes_form_one_cluster():
    boxes = [
        Box(center_xy=(-0.05, 0.9), size=(0.10, 0.10, 0.12)),
        Box(center_xy=(0.05, 0.9), size=(0.10, 0.10, 0.08)),  # shares the face x = 0
    ]
    frame = render(table_scene(boxes=boxes, floor_z=None), seed=3)
    planes, labels, mask = _segment_frame(frame)
    clusters = _clusters_by_size(labels, len(planes))
    assert len(clusters) == 1  # deliberate under-segmentation (method.md)
    objects = set(np.unique(mask[labels == clusters[0]]).tolist())
    assert {0, 1} <= objects


def test_depth_scaled_linking_keeps_a_far_noisy_wall_whole_and_a_near_step_apart():
    rng = np.random.default_rng(3)
    scaled = FrontendConfig(cluster_spacing_factor=2.0, cluster_noise_sigmas=3.0)
    # A wall at 3 m with Kinect-class noise (14 mm): the fixed 2 cm breaks it up.
    wall = 3.0 + rng.normal(0.0, 0.014, (30, 40))
    cloud = _cloud(wall)
    free = np.ones((30, 40), bool)
    fixed = euclidean_clusters(cloud, free, CFG.cluster_distance_m)
    grid = scaled.cluster_threshold_m(cloud[..., 2], 1, SMALL.fx)
    assert grid.shape == (30, 40) and float(grid.min()) > 0.05  # 2 x 3 cm + 3 x 14 mm
    whole = euclidean_clusters(cloud, free, grid)
    assert len(np.unique(fixed)) > 10 and len(np.unique(whole)) == 1
    # At 1 m the bound stays well under a 5 cm step (this camera's cells are 1 cm apart
    # there), so the step stays two segments.
    depth = np.full((30, 40), 1.0)
    depth[:, 20:] = 1.05
    near = _cloud(depth)
    near_grid = scaled.cluster_threshold_m(near[..., 2], 1, SMALL.fx)
    assert float(near_grid.max()) < 0.03
    assert len(np.unique(euclidean_clusters(near, free, near_grid))) == 2
    # The defaults keep the paper-era fixed distance everywhere.
    np.testing.assert_allclose(CFG.cluster_threshold_m(cloud[..., 2], 1, SMALL.fx), 0.02)
