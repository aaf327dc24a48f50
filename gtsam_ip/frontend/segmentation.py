"""Depth segmentation: plane segments, then Euclidean clusters of the remaining pixels.

Works on an organized camera-frame cloud at ``segmentation_stride`` (from
:func:`gtsam_ip.frontend.planes.organized_cloud`). Two 4-neighbours of the grid are linked
when both have valid depth, neither is a plane pixel and their 3D distance is below
``cluster_distance_m``; clusters are the connected components of that graph (PCL-style
Euclidean clustering restricted to image neighbours, which is what makes it fast). Touching
objects are deliberately one cluster (method.md, "Terms").

Segment ids are 0..S-1: the planes first, in plane order, then the clusters by size in grid cells
(largest first), ties broken by the raster position of their first pixel.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components


def _links(cloud: np.ndarray, free: np.ndarray, max_dist, axis: int) -> np.ndarray:
    """Whether each cell is linked to its next neighbour along ``axis`` (one cell shorter);
    ``max_dist`` is a number or an (h, w) grid (a link takes the larger of its two cells')."""
    a = [slice(None), slice(None)]
    b = [slice(None), slice(None)]
    a[axis], b[axis] = slice(None, -1), slice(1, None)
    a, b = tuple(a), tuple(b)
    diff = cloud[a] - cloud[b]
    if np.ndim(max_dist):
        limit = np.fmax(max_dist[a], max_dist[b])
    else:
        limit = max_dist
    close = np.einsum("ijk,ijk->ij", diff, diff) < limit * limit
    return close & free[a] & free[b]


def euclidean_clusters(cloud: np.ndarray, free: np.ndarray, max_dist) -> np.ndarray:
    """(h, w) int32 connected-component index of each ``free`` cell, -1 elsewhere;
    ``max_dist`` is a number or an (h, w) grid of per-cell distances.

    Component indices are arbitrary but deterministic; ``cloud`` must be finite where
    ``free`` is set.
    """
    h, w = free.shape
    idx = np.arange(h * w).reshape(h, w)
    right = _links(cloud, free, max_dist, axis=1)
    down = _links(cloud, free, max_dist, axis=0)
    src = np.concatenate([idx[:, :-1][right], idx[:-1, :][down]])
    dst = np.concatenate([idx[:, 1:][right], idx[1:, :][down]])
    graph = coo_matrix((np.ones(src.size, np.int8), (src, dst)), shape=(h * w, h * w))
    _, comp = connected_components(graph, directed=False)
    out = np.full((h, w), -1, np.int32)
    out[free] = comp.reshape(h, w)[free]
    return out


def segment_grid(
    cloud: np.ndarray,
    plane_labels: np.ndarray,
    num_planes: int,
    cluster_distance_m,
    min_cluster_cells: int,
) -> np.ndarray:
    """(h, w) int32 segment id per cell: plane k -> k, clusters num_planes.., -1 for none.

    ``plane_labels`` holds the plane index of each plane cell, -1 elsewhere; clusters of
    fewer than ``min_cluster_cells`` cells are dropped (-1). ``cluster_distance_m`` is a
    number or an (h, w) grid (the linking distance at each cell's depth).
    """
    valid = np.isfinite(cloud[..., 2])
    free = valid & (plane_labels < 0)
    labels = np.where(valid & (plane_labels >= 0), plane_labels, -1).astype(np.int32)
    if not free.any():
        return labels
    comp = euclidean_clusters(cloud, free, cluster_distance_m)
    flat = comp.ravel()
    cells = np.flatnonzero(flat >= 0)  # raster order
    ids, first, sizes = np.unique(flat[cells], return_index=True, return_counts=True)
    keep = sizes >= max(min_cluster_cells, 1)
    ids, first, sizes = ids[keep], first[keep], sizes[keep]
    order = np.lexsort((first, -sizes))
    remap = np.full(int(flat.max()) + 1, -1, np.int32)
    remap[ids[order]] = num_planes + np.arange(order.size, dtype=np.int32)
    labels.ravel()[cells] = remap[flat[cells]]
    # Plane cells were never free, so the assignment above leaves them intact.
    return labels


def upsample_labels(
    grid_labels: np.ndarray,
    stride: int,
    depth: np.ndarray,
    grid_depth: np.ndarray,
    max_depth_step,
) -> np.ndarray:
    """Full-resolution (H, W) labels from the nearest grid cell.

    Cell (i, j) sits at pixel (column ``j * stride``, row ``i * stride``). A pixel takes its
    cell's label only when its depth is within ``max_depth_step`` of the cell's (a pixel
    farther than that could not have been linked to the cell, and across a depth edge its
    nearest cell may lie on the other surface); other pixels and invalid depth get -1.
    ``max_depth_step`` is a number or a grid of the cells' values.
    """
    h, w = depth.shape
    gh, gw = grid_labels.shape
    rows = np.minimum((np.arange(h) + stride // 2) // stride, gh - 1)
    cols = np.minimum((np.arange(w) + stride // 2) // stride, gw - 1)
    # take(take(...)) is 5x faster than fancy indexing with [rows[:, None], cols].
    full = np.take(np.take(grid_labels, rows, axis=0), cols, axis=1)
    cell_z = np.take(np.take(grid_depth, rows, axis=0), cols, axis=1)
    if np.ndim(max_depth_step):
        max_depth_step = np.take(np.take(max_depth_step, rows, axis=0), cols, axis=1)
    with np.errstate(invalid="ignore"):
        same = np.abs(depth - cell_z) < max_depth_step  # False where either is NaN
    full[~same] = -1
    return full.astype(np.int32, copy=False)
