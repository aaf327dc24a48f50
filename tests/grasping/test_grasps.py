"""Grasp proposals on constructed clouds: the Fetch's jaw from its URDF, antipodal grasps
across a box's faces and none through the table, none where the cloud has a hole, the
mirror completion of a one-sided view, determinism; stray points off a can removed, a
sparsely seen face kept; the caller's test applied before the cut to the best candidates;
no jaw meeting a neighbour's cloud."""

from __future__ import annotations

import numpy as np
import pytest

from gtsam_ip.errors import ConfigError
from gtsam_ip.grasping.antipodal import AntipodalGrasps, GraspConfig, _without_isolated
from gtsam_ip.grasping.completion import mirror_completion, solid_cloud
from gtsam_ip.grasping.gripper import GripperGeometry, fetch_gripper
from gtsam_ip.mapping.model import voxel_downsample
from gtsam_ip.robot.push import SupportRect

TABLE_Z = 0.72


def table() -> SupportRect:
    T = np.eye(4)
    T[:3, 3] = [0.8, 0.0, TABLE_Z]
    return SupportRect(T, (0.6, 1.0), thickness=0.05)


def box_cloud(centre_xy, size, step=0.003, faces=("top", "-x", "+x", "-y", "+y")):
    """Points on a box's faces standing on the table (no bottom face)."""  # noqa: D401
    sx, sy, sz = size
    xs = np.arange(-sx / 2, sx / 2 + 1e-9, step)
    ys = np.arange(-sy / 2, sy / 2 + 1e-9, step)
    zs = np.arange(0.0, sz + 1e-9, step)
    parts = []
    if "top" in faces:
        X, Y = np.meshgrid(xs, ys)
        parts.append(np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, sz)]))
    for name, value in (("-x", -sx / 2), ("+x", sx / 2)):
        if name in faces:
            Y, Z = np.meshgrid(ys, zs)
            parts.append(np.column_stack([np.full(Y.size, value), Y.ravel(), Z.ravel()]))
    for name, value in (("-y", -sy / 2), ("+y", sy / 2)):
        if name in faces:
            X, Z = np.meshgrid(xs, zs)
            parts.append(np.column_stack([X.ravel(), np.full(X.size, value), Z.ravel()]))
    return np.vstack(parts) + np.array([centre_xy[0], centre_xy[1], TABLE_Z])


@pytest.fixture(scope="module")
def gripper() -> GripperGeometry:
    return fetch_gripper()


def test_the_fetch_jaw_from_its_urdf(gripper):
    # fetch_kinematics.md: each finger opens 5 cm (the jaw about 10 cm); the URDF's finger
    # boxes are 6 x 2 x 3 cm, their tips 2.5 cm ahead of gripper_link, the palm behind.
    assert gripper.max_opening == pytest.approx(0.1018, abs=5e-4)
    assert gripper.finger_length == pytest.approx(0.06)
    assert gripper.finger_width == pytest.approx(0.02)
    assert gripper.finger_height == pytest.approx(0.03)
    assert gripper.fingertip_x == pytest.approx(0.025)
    assert gripper.palm_x_max == pytest.approx(gripper.finger_base_x)
    with pytest.raises(ConfigError, match="behind the fingers"):
        GripperGeometry(0.1, 0.02, 0.06, 0.03, 0.025, -0.1, 0.0, 0.06, 0.03)


def test_a_box_gets_antipodal_grasps_across_its_faces_and_none_through_the_table(gripper):
    size = (0.06, 0.08, 0.12)
    cloud = box_cloud((0.8, 0.0), size)
    support = table()
    cands = AntipodalGrasps().propose(cloud, support, gripper)
    assert len(cands) >= 5
    corners_local = gripper.corners()
    for c in cands:
        # Across a pair of opposite faces: the closing direction along the box's x or y,
        # the fingers closing on its width along that axis.
        closing = np.abs(c.closing)
        axis = int(np.argmax(closing[:2]))
        assert closing[axis] > 0.9, c.summary()
        # What the fingers close on: the box's width along that axis (more when the jaw
        # closes a little askew, within the friction cone), never more than the opening.
        assert size[axis] - 0.01 <= c.width <= gripper.max_opening, c.summary()
        assert c.antipodal >= 0.5
        # The open hand is above the table everywhere.
        corners = corners_local @ c.T_base_hand[:3, :3].T + c.T_base_hand[:3, 3]
        assert np.min(corners[:, 2]) >= TABLE_Z + GraspConfig().support_clearance_m - 1e-9
    assert [c.score for c in cands] == sorted((c.score for c in cands), reverse=True)
    # A box wider than the jaw opens across that side gets no grasp across it.
    wide = AntipodalGrasps().propose(box_cloud((0.8, 0.0), (0.06, 0.2, 0.05)), support, gripper)
    assert wide and all(abs(c.closing[1]) < 0.5 for c in wide)


def test_a_cloud_with_a_hole_gets_no_grasp_there(gripper):
    cloud = box_cloud((0.8, 0.0), (0.06, 0.06, 0.24))
    z = cloud[:, 2] - TABLE_Z
    hole = (z > 0.08) & (z < 0.16)
    holed = cloud[~hole]
    cands = AntipodalGrasps().propose(holed, table(), gripper)
    assert cands
    for c in cands:
        # The closing region's centre: between the fingers, half a finger behind the tips.
        middle = c.T_base_hand[:3, 3] + c.approach * (
            gripper.fingertip_x - gripper.finger_length / 2
        )
        height = middle[2] - TABLE_Z
        assert not 0.09 < height < 0.15, c.summary()
    # The full bar does get grasps at mid height.
    full = AntipodalGrasps().propose(cloud, table(), gripper)
    mids = [
        c.T_base_hand[2, 3] - TABLE_Z
        for c in full
        if abs(c.approach[2]) < 0.3  # side grasps
    ]
    assert any(0.09 < m < 0.15 for m in mids)


def test_one_visible_side_is_not_enough_but_its_mirror_image_is(gripper):
    support = table()
    camera = np.array([0.1, 0.0, 1.4])  # in front of the box, above: sees -x, top
    seen = box_cloud((0.8, 0.0), (0.06, 0.08, 0.12), faces=("top", "-x", "-y"))
    assert AntipodalGrasps().propose(seen, support, gripper) == []
    full, inferred = mirror_completion(seen, support, camera)
    assert (~inferred).sum() == len(seen) and len(full) == 4 * len(seen)
    # The mirrored -x face lands on the unseen +x face (the box is 6 cm deep along x).
    back = full[inferred & (np.abs(full[:, 2] - TABLE_Z - 0.06) < 0.01)]
    assert np.max(back[:, 0]) == pytest.approx(0.83, abs=0.004)
    assert AntipodalGrasps().propose(full, support, gripper)
    solid = solid_cloud(seen, support, camera, 0.005)
    assert np.min(solid[:, 2]) == pytest.approx(TABLE_Z, abs=0.003)  # walls to the table


def test_proposals_are_deterministic_and_seeded(gripper):
    cloud = box_cloud((0.8, 0.05), (0.07, 0.07, 0.1))
    a = AntipodalGrasps().propose(cloud, table(), gripper, seed=3)
    b = AntipodalGrasps().propose(cloud, table(), gripper, seed=3)
    assert [c.summary() for c in a] == [c.summary() for c in b]
    # The box's voxelised cloud has more points than the samples: the seed picks which.
    other = AntipodalGrasps().propose(cloud, table(), gripper, seed=4)
    assert [c.summary() for c in other] != [c.summary() for c in a]
    with pytest.raises(ConfigError, match="non-finite"):
        AntipodalGrasps().propose(np.full((5, 3), np.nan), table(), gripper)
    assert AntipodalGrasps().propose(np.zeros((0, 3)), table(), gripper) == []


def can_cloud(centre_xy, radius=0.04, height=0.12, step=0.003):
    """Points on a can's side and top standing on the table."""
    a, z = np.meshgrid(np.arange(0, 2 * np.pi, step / radius), np.arange(0, height, step))
    side = np.column_stack([radius * np.cos(a.ravel()), radius * np.sin(a.ravel()), z.ravel()])
    xs = np.arange(-radius, radius, step)
    X, Y = np.meshgrid(xs, xs)
    inside = X**2 + Y**2 <= radius**2
    top = np.column_stack([X[inside], Y[inside], np.full(inside.sum(), height)])
    return np.vstack([side, top]) + np.array([centre_xy[0], centre_xy[1], TABLE_Z])


def test_stray_points_around_a_can_do_not_keep_the_fingers_from_its_axis(gripper):
    # A sparse ring of stray depth 1.3 cm outside an 8 cm can (a keyframe slightly off,
    # mixed pixels at the silhouette): it stands where the open fingers pass, so each
    # finger would stop at it, short of the can's widest part, and the jaw squeeze the
    # can out. Outlier removal drops it: the best grasp holds the can's axis between the
    # fingers.
    centre = np.array([0.8, 0.0, TABLE_Z + 0.06])
    ang = np.arange(0, 2 * np.pi, np.pi / 9)
    ring = np.column_stack([0.053 * np.cos(ang), 0.053 * np.sin(ang), np.zeros(len(ang))])
    ring = np.vstack([ring, ring + [0, 0, 0.03]]) + centre
    cloud = np.vstack([can_cloud(centre[:2]), ring])

    def axis_in_hand(config):
        cands = AntipodalGrasps(config).propose(cloud, table(), gripper)
        assert cands
        T = cands[0].T_base_hand  # noqa: N806
        return T[:3, :3].T @ (centre - T[:3, 3])

    x, y, _ = axis_in_hand(GraspConfig())
    assert gripper.fingertip_x - gripper.finger_length < x < gripper.fingertip_x
    assert abs(y) < 0.005
    x, _, _ = axis_in_hand(GraspConfig(outlier_radius_voxels=0))
    assert x > gripper.fingertip_x  # without it: the axis beyond the fingertips


def test_the_outlier_removal_drops_stray_points_off_a_can_and_keeps_the_can():
    # Stray depth 1.5 cm outside an 8 cm can, every 2 cm around it at two heights: each such
    # point stands alone; every point of the can's surface has neighbours within a voxel.
    centre = np.array([0.8, 0.0, TABLE_Z + 0.05])
    ang = np.arange(0, 2 * np.pi, 0.02 / 0.055)
    ring = np.column_stack([0.055 * np.cos(ang), 0.055 * np.sin(ang), np.zeros(len(ang))])
    stray = np.vstack([ring, ring + [0, 0, 0.04]]) + centre
    cfg = GraspConfig()
    can, _ = voxel_downsample(
        can_cloud(centre[:2]), np.zeros((len(can_cloud(centre[:2])), 3), np.uint8), cfg.voxel_m
    )
    kept = _without_isolated(
        np.vstack([can, stray]), cfg.outlier_radius_voxels * cfg.voxel_m, cfg.outlier_min_neighbours
    )
    assert len(kept) == len(can)
    assert np.allclose(np.sort(kept, axis=0), np.sort(can, axis=0))


def sparse_ended_box(spacing: float) -> np.ndarray:
    """A 7 x 9 x 12 cm box whose +-x faces (7 cm apart) were seen sparsely: one point per
    ``spacing`` there, 3 mm elsewhere (the faces the camera saw head-on)."""
    size = (0.07, 0.09, 0.12)
    dense = box_cloud((0.8, 0.0), size, faces=("top", "-y", "+y"))
    ys = np.arange(-size[1] / 2, size[1] / 2 + 1e-9, spacing)
    zs = np.arange(0.0, size[2] + 1e-9, spacing)
    Y, Z = np.meshgrid(ys, zs)  # noqa: N806
    ends = [
        np.column_stack([np.full(Y.size, x), Y.ravel(), Z.ravel()]) + [0.8, 0.0, TABLE_Z]
        for x in (-size[0] / 2, size[0] / 2)
    ]
    return np.vstack([dense, *ends])


def test_a_sparsely_seen_face_keeps_the_grasps_across_it(gripper):
    # The box's +-x faces seen with a point every 8 mm: the radius removal keeps them, and
    # with them the grasps closing across the box's 7 cm (contacts on those faces). The
    # statistical removal (outlier_neighbours 20, the former default) took nearly half of
    # their points as outliers, and every such grasp with them.
    cloud = sparse_ended_box(0.008)

    def across(config):
        cands = AntipodalGrasps(config).propose(cloud, table(), gripper)
        return [c for c in cands if abs(c.closing[0]) > 0.9]

    kept = across(GraspConfig())
    assert len(kept) >= 5
    for c in kept:
        assert c.width == pytest.approx(0.07, abs=0.006), c.summary()
    assert across(GraspConfig(outlier_radius_voxels=0, outlier_neighbours=20)) == []


def test_accept_is_applied_before_the_cut_to_max_candidates(gripper):
    # Only side grasps accepted (no approach from above) and at most 3 returned: 3 side
    # grasps come back, not what is left of the best 3 once the top-down ones go.
    cloud = box_cloud((0.8, 0.0), (0.06, 0.08, 0.12))
    cfg = GraspConfig(max_candidates=3, top_down_weight=1.0)
    best = AntipodalGrasps(cfg).propose(cloud, table(), gripper)
    assert len(best) == 3 and all(c.approach[2] < -0.7 for c in best)

    def side(c):
        return abs(c.approach[2]) < 0.3

    sides = AntipodalGrasps(cfg).propose(cloud, table(), gripper, accept=side)
    assert len(sides) == 3 and all(side(c) for c in sides)


def test_candidates_closing_on_too_little_of_the_model_are_dropped(gripper):
    # A 4 x 4 x 5 cm box: a few hand poses close on little of it (under 150 points at 4 mm
    # spacing, an edge or a corner between the fingers); the closed loop's grasps with so
    # few points almost never held their object. They go; the others stay.
    cloud = box_cloud((0.8, 0.0), (0.04, 0.04, 0.05))
    loose = AntipodalGrasps(GraspConfig(min_closing_points=10)).propose(cloud, table(), gripper)
    kept = AntipodalGrasps().propose(cloud, table(), gripper)
    threshold = GraspConfig().min_closing_points
    assert any(c.points < threshold for c in loose)
    assert kept and all(c.points >= threshold for c in kept)


def test_no_jaw_meets_a_neighbour_and_one_far_above_changes_nothing(gripper):
    # A box with a taller box 2.5 cm beside it: no candidate's open fingers or palm come
    # within the collision margin of the neighbour, and none holds it between the fingers. A
    # cloud far above them, beyond the jaw's reach, changes none of the candidates.
    support = table()
    cloud = box_cloud((0.8, 0.0), (0.06, 0.06, 0.1))
    neighbour = box_cloud((0.8, 0.085), (0.06, 0.06, 0.16))
    cfg = GraspConfig()
    cands = AntipodalGrasps(cfg).propose(cloud, support, gripper, neighbour)
    assert cands
    bare = AntipodalGrasps(cfg).propose(cloud, support, gripper)
    assert len(bare) > len(cands) or any(
        not np.allclose(a.T_base_hand, b.T_base_hand) for a, b in zip(bare, cands, strict=False)
    )
    m = cfg.collision_margin_m
    for c in cands:
        T = c.T_base_hand
        q = (neighbour - T[:3, 3]) @ T[:3, :3]  # hand frame
        for centre, half in gripper.boxes():
            assert not np.any(np.all(np.abs(q - centre) <= half + m - 1e-6, axis=1)), c.summary()
        # Between the fingers: none of the neighbour.
        gap = (
            (q[:, 0] >= gripper.finger_base_x)
            & (q[:, 0] <= gripper.fingertip_x)
            & (np.abs(q[:, 1]) < gripper.max_opening / 2)
            & (np.abs(q[:, 2]) <= gripper.finger_height / 2)
        )
        assert not gap.any(), c.summary()
    far = box_cloud((0.8, 0.0), (0.3, 0.3, 0.01)) + [0.0, 0.0, 0.6]
    above = AntipodalGrasps(cfg).propose(cloud, support, gripper, np.vstack([neighbour, far]))
    assert len(above) == len(cands)
    for a, b in zip(above, cands, strict=True):
        assert np.allclose(a.T_base_hand, b.T_base_hand) and a.score == pytest.approx(b.score)
