"""Depth-only relocalisation on constructed clouds: a pushed box's visible faces are found on
the segment it moved to, with its motion, and not on a can beside it; nothing is found out of
the radius or from too few points."""

from __future__ import annotations

import numpy as np

from gtsam_ip.geometry import make_T, transform_points
from gtsam_ip.registration.depth_relocalise import relocalise


def turn_y(angle: float) -> np.ndarray:
    """A rotation about the camera's y axis (down: a table's normal seen from the front)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


ARGS = dict(
    radius_m=0.2,
    coarse_m=0.03,
    fine_m=0.01,
    min_fitness=0.6,
    min_coverage=0.6,
    voxel_m=0.005,
    max_candidates=3,
)


def box_faces(centre, size=(0.08, 0.12, 0.1), step=0.004) -> np.ndarray:
    """The faces of a box a camera on -z sees (its top, -z in camera terms, and its front),
    in camera coordinates (x right, y down, z forward)."""
    sx, sy, sz = size
    a = np.arange(-0.5, 0.5 + 1e-9, step / max(size))
    u, v = np.meshgrid(a, a)
    u, v = u.ravel(), v.ravel()
    front = np.stack([u * sx, v * sy, np.full_like(u, -sz / 2)], axis=1)
    side = np.stack([np.full_like(u, -sx / 2), u * sy, v * sz], axis=1)
    return np.concatenate([front, side]) + np.asarray(centre)


def can(centre, radius=0.035, height=0.1, step=0.004) -> np.ndarray:
    theta = np.linspace(-np.pi / 2, np.pi / 2, int(np.pi * radius / step))
    y = np.arange(-height / 2, height / 2, step)
    t, yy = np.meshgrid(theta, y)
    pts = np.stack([radius * np.sin(t), yy, -radius * np.cos(t)], axis=-1).reshape(-1, 3)
    return pts + np.asarray(centre)


def test_a_pushed_box_is_found_where_it_went_with_its_motion():
    rest = box_faces((0.0, 0.0, 0.9))
    motion = make_T(turn_y(0.15), (0.08, 0.0, 0.01))  # pushed, turned a little
    # Turn about the box's own centre, then shift: as a push does.
    centre = np.array([0.0, 0.0, 0.9])
    M_true = make_T(t=centre) @ motion @ make_T(t=-centre)  # noqa: N806
    moved = transform_points(M_true, rest)
    clouds = [(4, can((-0.1, 0.0, 0.9))), (7, moved)]
    found = relocalise(rest, clouds, **ARGS)
    assert found and found[0].segment == 7
    assert found[0].fitness > 0.9 and found[0].rmse_m < 0.003
    err = transform_points(found[0].M_cur, rest) - moved
    assert np.abs(err).max() < 0.005
    # The can is a candidate too (within the radius) but the box's faces do not fit it.
    assert all(c.segment != 4 for c in found)
    # Nor is the box found on a segment of it and its neighbour together: the segment is
    # not that object.
    both = np.concatenate([moved, transform_points(make_T(t=(0.0, 0.13, 0.0)), moved)])
    assert relocalise(rest, [(9, both)], **ARGS) == []


def test_nothing_out_of_reach_or_from_too_few_points():
    rest = box_faces((0.0, 0.0, 0.9))
    far = transform_points(make_T(t=(0.4, 0.0, 0.0)), rest)
    assert relocalise(rest, [(1, far)], **ARGS) == []
    assert relocalise(rest[:5], [(1, rest)], **ARGS) == []
    assert relocalise(rest, [(1, rest[:5])], **ARGS) == []


def test_the_same_inputs_give_the_same_motion():
    rest = box_faces((0.0, 0.0, 0.9))
    moved = transform_points(make_T(turn_y(0.1), (0.06, 0.0, 0.0)), rest)
    a = relocalise(rest, [(2, moved)], **ARGS)
    b = relocalise(rest, [(2, moved)], **ARGS)
    assert a and np.array_equal(a[0].M_cur, b[0].M_cur)
