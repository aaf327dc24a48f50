"""Object metrics on hand-built inputs with known answers, and the discovery evaluation on the
constructed tabletop (known objects, poses and masks)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gtsam_ip.eval.discovery import DiscoveryConfig, GroundTruth, RunData, evaluate_discovery
from gtsam_ip.eval.objects import (
    Surface,
    camera_motion_errors,
    map_to_object,
    mask_iou,
    mean_pose,
    model_scores,
    motion_errors,
)
from gtsam_ip.geometry import inv_T, make_T
from gtsam_ip.pipeline import Pipeline
from gtsam_ip.types import ObjectInfo

try:
    from .management.synthetic import Tabletop
except ImportError:  # pragma: no cover
    from management.synthetic import Tabletop


def box_mesh(size):
    sx, sy, sz = np.asarray(size) / 2
    v = np.array([[x, y, z] for x in (-sx, sx) for y in (-sy, sy) for z in (-sz, sz)])
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tri = [t for a, b, c, d in faces for t in ((a, b, c), (a, c, d))]
    return v.astype(float), np.array(tri, np.int64)


def test_mask_iou():
    a = np.zeros((4, 4), bool)
    b = np.zeros((4, 4), bool)
    a[:2], b[1:3] = True, True
    assert mask_iou(a, b) == pytest.approx(4 / 12)
    assert mask_iou(a, a) == 1.0 and mask_iou(b * False, a * False) == 0.0


def test_surface_distances_and_samples():
    s = Surface(*box_mesh((0.2, 0.1, 0.1)))
    assert s.area_m2 == pytest.approx(2 * (0.02 + 0.02 + 0.01))
    d = s.distance(np.array([[0, 0, 0.05], [0, 0, 0.08], [0.13, 0, 0], [0, 0, 0]]))
    np.testing.assert_allclose(d, [0.0, 0.03, 0.03, 0.05], atol=1e-6)
    pts = s.sample(0.005, np.random.default_rng(0))
    assert abs(len(pts) - s.area_m2 / 0.005**2) <= 1
    assert s.distance(pts).max() < 1e-6
    # Spread over all faces in proportion to their area.
    top = np.abs(pts[:, 2] - 0.05) < 1e-6
    assert abs(top.mean() - 0.02 / s.area_m2) < 0.03


def test_model_scores_count_outliers_and_coverage():
    s = Surface(*box_mesh((0.1, 0.1, 0.1)))
    rng = np.random.default_rng(1)
    face = np.stack([rng.uniform(-0.05, 0.05, 900), rng.uniform(-0.05, 0.05, 900)], 1)
    on_top = np.column_stack([face, np.full(900, 0.05)])
    outliers = on_top[:100] + [0, 0, 0.05]  # 5 cm above the top face
    points = np.concatenate([on_top, outliers])
    T_map_obj = make_T(Rotation.from_rotvec([0.2, 0.1, 0.3]).as_matrix(), [0.3, -0.1, 0.8])  # noqa: N806
    points_map = (points - 0) @ T_map_obj[:3, :3].T + T_map_obj[:3, 3]
    samples = s.sample(0.004, np.random.default_rng(2))
    r = model_scores(points_map, inv_T(T_map_obj), s, samples, 0.01, 0.005)
    assert r["purity"] == pytest.approx(0.9)
    assert r["accuracy_m"] == pytest.approx(0.1 * 0.05, rel=1e-3)
    # One face of six, plus the 5 mm bands of the four side faces along its edges.
    assert r["completeness"] == pytest.approx(1 / 6 + 4 * 0.1 * 0.005 / 0.06, abs=0.02)
    empty = model_scores(np.zeros((0, 3)), np.eye(4), s, samples, 0.01, 0.005)
    assert empty["purity"] == 0.0 and empty["points"] == 0


def test_motion_errors_measure_drift_at_the_object():
    rng = np.random.default_rng(3)
    T_obj_cam = {  # noqa: N806
        i: make_T(Rotation.from_rotvec(rng.normal(0, 0.3, 3)).as_matrix(), rng.normal(0, 0.5, 3))
        for i in range(3)
    }
    C = make_T(Rotation.from_rotvec([0.3, -0.2, 0.1]).as_matrix(), [0.1, 0.2, 0.9])  # noqa: N806
    exact = {i: C @ T for i, T in T_obj_cam.items()}  # T_map_cam = T_map_obj @ T_obj_cam
    t, r = motion_errors(exact, T_obj_cam, [(0, 1), (1, 2)])
    np.testing.assert_allclose(t, 0, atol=1e-12)
    np.testing.assert_allclose(r, 0, atol=1e-7)
    # At frame 2 the map has drifted: the object seen 2 mm off and turned 1 degree about
    # its own origin.
    drift = make_T(Rotation.from_rotvec([0, 0, np.radians(1)]).as_matrix(), [0.002, 0, 0])
    est = dict(exact)
    est[2] = C @ inv_T(drift) @ T_obj_cam[2]
    t, r = motion_errors(est, T_obj_cam, [(1, 2)])
    assert t[0] == pytest.approx(0.002, rel=1e-6) and np.degrees(r[0]) == pytest.approx(1.0)
    # The camera-motion error of the same drift adds the camera's lever arm.
    assert camera_motion_errors(est, T_obj_cam, [(1, 2)])[0] > 0.002
    # The map frame seen from the object is recovered by the average.
    np.testing.assert_allclose(map_to_object(exact, T_obj_cam), inv_T(C), atol=1e-9)
    assert map_to_object({}, T_obj_cam) is None
    np.testing.assert_allclose(mean_pose([C, C]), C, atol=1e-12)


def test_discovery_on_the_constructed_tabletop():
    scene = Tabletop(seed=11)
    sizes = {"a": (0.08, 0.1, 0.08), "b": (0.08, 0.1, 0.08)}
    scene.add_box("a", (-0.12, 0.9), size=sizes["a"])
    scene.add_box("b", (0.12, 0.9), size=sizes["b"])
    pipe = Pipeline()
    poses: dict[str, dict[int, np.ndarray]] = {"a": {}, "b": {}}
    masks = {}
    for i in range(2):
        if i == 1:
            scene.push("b", 0.0, 0.08)
        meas = scene.measure(i)
        pipe.process_measurements(meas)
        for name, obj in scene.objects.items():
            poses[name][i] = obj.T_cam_obj.copy()
        labels = meas.segment_labels
        masks[i] = np.where(labels == 1, 0, np.where(labels == 2, 1, -1))
    result = pipe.finish(2)
    summary = result.summary()
    run = RunData(
        maps={m.id: m for m in result.maps},
        entries={m["id"]: m for m in summary["maps"]},
        segments={"first": result.first_segments, "last": result.last_segments},
        events=result.events,
    )
    objects = [ObjectInfo(n, k, {}, *box_mesh(sizes[n])) for k, n in enumerate(("a", "b"))]
    truth = GroundTruth(
        objects=objects,
        T_world_cam={0: np.eye(4), 1: np.eye(4)},
        T_world_obj=poses,
        masks=masks,
        frames=[0, 1],
    )
    m = evaluate_discovery(run, truth, DiscoveryConfig(surface_spacing_m=0.004))
    by_name = {o["name"]: o for o in m["objects"]}
    b = by_name["b"]
    assert b["moved_apart"] and b["discovered"] and b["map_id"] == "m2"
    assert b["purity"] > 0.98 and b["tracking_error_mm"] < 2 and b["tracking_pairs"] == 1
    assert b["model_accuracy_mm"] < 2
    a = by_name["a"]
    assert not a["moved_apart"] and not a["discovered"] and a["map_id"] is None
    assert m["objects_discovered"] == 1 and m["objects_moved_apart"] == 1
    assert m["false_splits"] == 0 and m["maps_contaminated"] == 0 and m["splits"] == 1
