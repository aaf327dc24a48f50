"""The SLAM pipeline: one driver from a sequence through the front end, registration and map
management to a :class:`~gtsam_ip.results.RunResult`.

Per frame (method.md): the front end extracts points, planes and segments; every active map
registers the frame (one descriptor matching pass for all maps); each map classifies the
segments (Algorithm 1); the contamination guard holds back maps that share segments
(eq. 5); maps with matched segments split (Algorithm 2), the others take the frame as a
keyframe when the keyframe policy says so; segments no map knows go to the nearest map
(III-F). The first usable frame starts one static map holding the whole scene; a static
scene seen by a moving camera stays one map that never splits.

This module does no file I/O (see :mod:`gtsam_ip.outputs`). :func:`run_sequence` is the one
frame loop: the CLI, the tools, the fixtures and the tests all use it.
"""

from __future__ import annotations

import functools
import logging
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from scipy.spatial import cKDTree

from gtsam_ip.config import ConfigSection, bounded, load_yaml_mapping
from gtsam_ip.errors import GtsamIpError, InputError
from gtsam_ip.frontend.config import FrontendConfig
from gtsam_ip.frontend.extractor import FrontEnd
from gtsam_ip.frontend.measurements import FrameMeasurements
from gtsam_ip.geometry import inv_T, pose_delta, transform_points
from gtsam_ip.management.classify import MATCHED, REGISTERED, SegmentClasses, classify_frame
from gtsam_ip.management.config import ManagementConfig
from gtsam_ip.management.contamination import (
    find_contamination,
    maps_at_risk,
    resolve_by_coverage,
)
from gtsam_ip.management.dense_stage import DenseStage
from gtsam_ip.management.divide import (
    MOVED,
    before_division,
    divide_by_motion,
    divide_segment,
)
from gtsam_ip.management.evidence import MapEvidence, motion_fits, pixels_per_sample
from gtsam_ip.management.mapset import FrameRegistration, MapSet, MapTrack, kinematic_prior
from gtsam_ip.management.motion_test import (
    chi2_threshold,
    dense_confirmation,
    motion_chi2,
    pose_covariance,
)
from gtsam_ip.management.novel import assign_novel, novel_segments
from gtsam_ip.management.recovery import prediction, recover
from gtsam_ip.management.refine import FrameInliers, refine_frames, replay_fusion
from gtsam_ip.management.splitter import (
    DOMINANT,
    SplitChild,
    SplitPlan,
    execute_split,
    moved_apart,
    plan_split,
)
from gtsam_ip.mapping.config import MapConfig
from gtsam_ip.mapping.model import free_space_test
from gtsam_ip.mapping.object_map import ObjectMap
from gtsam_ip.registration.config import RegistrationConfig
from gtsam_ip.registration.dense import DenseImage
from gtsam_ip.registration.register import register_at_pose, register_segments, segment_counts
from gtsam_ip.registration.types import MotionGate, PosePrior, RegistrationResult
from gtsam_ip.results import (
    FrameReport,
    MapFrameReport,
    MapRecord,
    RunResult,
    SegmentSnapshot,
    SplitSnapshot,
)
from gtsam_ip.text import plural
from gtsam_ip.types import RGBDFrame, stamp_offset_summary

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PipelineConfig(ConfigSection):
    """The whole configuration of a run; written next to every run's outputs."""

    frontend: FrontendConfig = field(default_factory=FrontendConfig)
    registration: RegistrationConfig = field(default_factory=RegistrationConfig)
    mapping: MapConfig = field(default_factory=MapConfig)
    management: ManagementConfig = field(default_factory=ManagementConfig)
    seed: int = bounded(
        0,
        0,
        doc="Seed of the registration RANSAC (frame i uses seed + i); the front end's plane "
        "RANSAC has its own, frontend.seed. The same inputs and seeds give the same outputs.",
    )
    final_refine: bool = bounded(
        True,
        doc="After the final optimisation, re-solve every non-keyframe pose on its "
        "registration inliers against the final landmarks, so that all frames of a map refer "
        "to one landmark estimate (otherwise a frame keeps the landmarks of its registration "
        "time).",
    )


def load_config(path: str | Path | None) -> PipelineConfig:
    """The configuration in a YAML file (any key left out keeps its default).

    Every error is a one-line ConfigError naming the file and the key.
    """
    if path is None:
        return PipelineConfig()
    return PipelineConfig.from_dict(load_yaml_mapping(path), where=str(Path(path)))


class Pipeline:
    """Multi-map sparse RGB-D SLAM: feed frames in order with :meth:`process`."""

    def __init__(self, config: PipelineConfig | None = None):
        self.config = config or PipelineConfig()
        self.frontend = FrontEnd(self.config.frontend)
        self.maps = MapSet()
        self.dense = DenseStage(
            self.config.registration,
            self.config.frontend.depth_sigma_m,
            self.config.management,
        )
        self.reports: list[FrameReport] = []
        self.events: list[dict[str, Any]] = []
        self._splits: list[SplitSnapshot] = []
        self._first_segments: SegmentSnapshot | None = None
        self._last_segments: SegmentSnapshot | None = None
        self._last_measurements: FrameMeasurements | None = None
        self._kept_segments: dict[str, SegmentSnapshot] = {}
        self._first_rgb: np.ndarray | None = None
        self._intrinsics = None
        self._gt_T_world_cam: dict[int, np.ndarray] = {}
        self._depth_offsets_ns: list[int] = []  # depth stamp minus colour stamp, per frame
        self.priors: dict[str, PosePrior] = {}  # this frame's kinematic priors, by map
        self.kinematics_only: set[str] = set()  # maps tracked on the kinematic prior alone
        #: A map's depth evidence of this frame, measured on demand (set with the dense step).
        self._measure_evidence: Callable[[str], MapEvidence | None] | None = None
        self._next_gates: dict[str, MotionGate] = {}  # for the next frame (expect_motion)
        self.gates: dict[str, MotionGate] = {}  # this frame's motion gates, by map

    def process(self, frame: RGBDFrame, next_frame: RGBDFrame | None = None) -> FrameReport:
        """Process one frame (the first usable one starts the static map); its report.
        ``next_frame``, the frame to be processed next if known, has its SIFT started while
        this one is registered and mapped (the same results, less waiting).

        A frame the front end rejects (images of the wrong shape or type) is reported
        unregistered with the reason; the run goes on.
        """
        t0 = time.perf_counter()
        if frame.ground_truth is not None and frame.ground_truth.T_world_cam is not None:
            self._gt_T_world_cam[frame.index] = frame.ground_truth.T_world_cam
        if frame.depth_timestamp_ns is not None:
            self._depth_offsets_ns.append(frame.depth_offset_ns)
        beside = None
        if self.config.registration.dense_refine:
            # The dense stage's image and its alignments from each map's constant-velocity
            # guess need no keypoints: they run while SIFT computes (a core is free then).
            beside = functools.partial(self.dense.guesses, frame, self.maps)
        try:
            meas = self.frontend.process(frame, beside_sift=beside)
        except InputError as exc:
            return self.skip(frame.index, f"unusable frame: {exc}", frame.timestamp_ns)
        finally:
            if next_frame is not None:
                self.frontend.prefetch(next_frame)
        timing = {f"frontend_{k}": v for k, v in meas.timing_ms.items() if k != "total"}
        timing["frontend"] = meas.timing_ms.get("total", (time.perf_counter() - t0) * 1e3)
        return self.process_measurements(meas, timing, t0)

    def process_measurements(
        self,
        meas: FrameMeasurements,
        timing_ms: dict[str, float] | None = None,
        t_start: float | None = None,
    ) -> FrameReport:
        """Process one frame's measurements (from this front end or another); its report.

        ``timing_ms`` holds the stages already timed; ``t_start`` (``time.perf_counter``)
        when the frame's processing began, for its total time.
        """
        t0 = time.perf_counter() if t_start is None else t_start
        report = FrameReport(
            frame_index=meas.frame_index,
            timestamp_ns=meas.timestamp_ns,
            registered=False,
            num_points=len(meas.points),
            num_planes=len(meas.planes),
            timing_ms=dict(timing_ms or {}),
        )
        if not self.maps.active():
            self._start(meas, report)
        else:
            self._step(meas, report)
        report.timing_ms["total"] = (time.perf_counter() - t0) * 1e3
        self.reports.append(report)
        self._last_measurements = meas
        if not report.registered:
            log.info("frame %d not registered: %s", report.frame_index, report.reason)
        return report

    @property
    def last_measurements(self) -> FrameMeasurements | None:
        """The latest processed frame's measurements (None before the first)."""
        return self._last_measurements

    @property
    def last_segments(self) -> SegmentSnapshot | None:
        """The latest processed frame's segments and the maps each registered to, after
        that frame's splits and novel assignments."""
        return self._last_segments

    def keep_segments(self, label: str) -> None:
        """Keep the latest frame's segment snapshot in the result under ``label`` (in
        ``segments.npz``), e.g. the last view of an object before it is taken away."""
        if self._last_segments is not None:
            self._kept_segments[label] = self._last_segments

    def expect_motion(self, map_id: str, gate: MotionGate) -> None:
        """What the caller did to map ``map_id``'s object before the next frame (a push):
        that frame's registration of the map, and its recovery's candidates, keep to
        ``gate``. Identical objects and self-similar textures give other consensuses (the
        unmoved twin, the box turned half round) that the motion rules out."""
        self._next_gates[map_id] = gate

    def retire(self, map_id: str, reason: str) -> None:
        """End an active map without children (``reason``, e.g. ``"grasped"``: its object
        left the scene): it is no longer registered, and keeps its status in the results."""
        track = self.maps[map_id]
        if not track.active or track.map.static:
            raise ValueError(f"map {map_id} is not an active object map")
        frame = self.reports[-1].frame_index if self.reports else 0
        self.maps.end(map_id, frame, [], reason=reason)
        self.events.append(
            {"frame": int(frame), "event": "map_retired", "map": map_id, "reason": reason}
        )

    def skip(self, frame_index: int, reason: str, timestamp_ns: int | None = None) -> FrameReport:
        """Report a frame that was not processed (e.g. it could not be read) as unregistered."""
        report = FrameReport(frame_index, timestamp_ns, registered=False, reason=reason)
        self.reports.append(report)
        log.info("frame %d not registered: %s", frame_index, reason)
        return report

    # ------------------------------------------------------------------ the first map
    def _start(self, meas: FrameMeasurements, report: FrameReport) -> None:
        usable = meas.active_segment_ids()
        if not usable or (
            len(meas.points) < self.config.registration.min_inliers and len(meas.planes) < 3
        ):
            report.reason = (
                f"cannot start a map: {plural(len(meas.points), 'point measurement')} and "
                f"{plural(len(meas.planes), 'plane')} in {plural(len(usable), 'usable segment')}"
            )
            return
        t = time.perf_counter()
        m = ObjectMap(self.maps.new_map_id(), self.config.mapping, static=True, ids=self.maps.ids)
        m.initialize(meas)  # the frame is the first keyframe, at the identity
        track = self.maps.add(m, meas.frame_index, np.eye(4))
        if meas.frame is not None and meas.frame.T_base_cam is not None:
            track.T_map_base = inv_T(meas.frame.T_base_cam)  # the map frame is this camera's
        self._event(
            meas,
            "map_created",
            map=m.id,
            parent=None,
            reason="start",
            static=True,
            segments=usable,
            point_landmarks=m.num_point_landmarks,
            plane_landmarks=m.num_plane_landmarks,
        )
        report.registered, report.keyframe, report.map_id = True, True, m.id
        report.T_map_cam = np.eye(4)
        report.num_inliers = len(meas.points)
        report.maps[m.id] = MapFrameReport(True, None, len(meas.points), True)
        classes = {m.id: SegmentClasses(m.id, registered=set(usable))}
        self._remember_segments(meas, classes)
        if self.config.registration.dense_refine and meas.frame is not None:
            # The first frame is the map's first dense reference, so that the second frame
            # is refined too (without it, it kept its sparse pose: 8.4 mm off on TUM fr1_rpy
            # where the refined ones are 1-2 mm).
            img, _ = self.dense.frame_image(meas)
            self.dense.update_references(meas, img, classes, set(), self.maps)
        self._first_rgb = np.array(meas.frame.rgb) if meas.frame is not None else None
        self._intrinsics = meas.intrinsics
        report.timing_ms["mapping"] = (time.perf_counter() - t) * 1e3

    # ------------------------------------------------------------------ every later frame
    def _step(self, meas: FrameMeasurements, report: FrameReport) -> None:
        cfg = self.config
        self.kinematics_only: set[str] = set()  # maps tracked on the kinematic prior alone
        self._measure_evidence = None  # (this frame's, set with the dense step)
        t = time.perf_counter()
        self.priors = priors = {
            t.id: p
            for t in self.maps.active()
            if (p := kinematic_prior(t, meas.frame, cfg.management)) is not None
        }
        active = {t.id for t in self.maps.active()}
        self.gates = {k: g for k, g in self._next_gates.items() if k in active}
        self._next_gates = {}
        regs = self.maps.register(
            meas, cfg.registration, seed=cfg.seed + meas.frame_index, priors=priors | self.gates
        )
        #: map -> (how, inliers, the candidates not tried yet) of the recovered registrations
        #: this frame; reported (``tracking_recovered``) once the checks have kept them.
        self._recovered: dict[str, tuple[str, int, Iterator | None]] = {}
        if cfg.registration.recovery:
            self._recover(meas, regs)
        report.timing_ms["registration"] = (time.perf_counter() - t) * 1e3
        t = time.perf_counter()

        foreign = _foreign_points(regs)
        dense_frame = None
        rescued: dict[str, np.ndarray] = {}  # map -> T_map_cam from the dense step alone
        evidence: dict[str, MapEvidence] = {}
        if cfg.registration.dense_refine and meas.frame is not None:
            # 1. Each map's sparse pose refined against its previous frame (dense.py), and
            # what its previous frame says about this one's segments (evidence.py).
            t_dense = time.perf_counter()
            dense_frame, rescued = self.dense.refine(meas, regs, self.maps)
            self._hold_to_kinematics(meas, regs, rescued, priors)
            if cfg.management.evidence:
                evidence = self._checked_evidence(meas, dense_frame, regs, rescued, priors)
            report.timing_ms["dense"] = (time.perf_counter() - t_dense) * 1e3
            t += time.perf_counter() - t_dense  # "mapping" is the rest
        else:
            # No dense stage: the kinematic gate holds the registration (and the recovery's
            # candidate, found without the prior) all the same.
            self._hold_to_kinematics(meas, regs, rescued, priors)
        for k, (how, inliers, _) in self._recovered.items():
            self._event(meas, "tracking_recovered", map=k, how=how, inliers=inliers)
        if dense_frame is not None:
            for k, (segment, fitness, agreement) in self.dense.relocalised.items():
                if k in rescued:  # (its evidence held)
                    self._event(
                        meas,
                        "tracking_relocalised_by_depth",
                        map=k,
                        segment=segment,
                        fitness=round(fitness, 3),
                        agreement=round(agreement, 3),
                    )

        # 2. Classification (Algorithm 1, extended by depth) and the contamination guard (eq. 5).
        # Whether the camera moved is decided once, before any map's state is updated (the
        # same answer whatever the map order).
        camera_still = self._camera_still(regs, rescued)
        # (map, segment) -> the segment's registration alone to the map on its unexplained
        # matches, as the division by motion made it: the split plan's own, not made again.
        alone_regs: dict[tuple[str, int], RegistrationResult] = {}
        classes = self._classify(meas, regs, evidence)
        if cfg.management.divide_shared_segments:
            self._divide_shared(meas, regs, rescued, classes, evidence)
        if cfg.management.divide_moved_segments:
            self._divide_moved(meas, regs, classes, evidence, dense_frame, camera_still, alone_regs)
        if evidence:
            self._contested_evidence(classes, evidence)
            seniority = {
                t.id: (-len(t.map.keyframes), t.created_frame, t.id)
                for t in self.maps.active()
                if not t.map.static
            }
            contested = resolve_by_coverage(
                list(classes.values()),
                evidence,
                cfg.management,
                seniority,
                lambda a, b: self._same_place(a, b, regs, rescued),
            )
            for given_up in contested:
                self._event(meas, "contamination_resolved", **given_up)
        for k, c in classes.items():
            self.maps[k].depth_tracked = bool(c.dense) or k in rescued
        contamination = find_contamination(list(classes.values()))
        at_risk = maps_at_risk(contamination)
        for c in contamination:
            self._event(meas, "contamination_skip", **c.to_dict())

        # 3. Which maps split, which want a keyframe.
        plans: dict[str, SplitPlan] = {}
        wants_keyframe: dict[str, bool] = {}
        deferred: set[int] = set()  # the static map's matched segments no motion was found for
        for track in self.maps.active():
            k, fr = track.id, regs[track.id]
            r = fr.result
            report.maps[k] = MapFrameReport(
                r.success,
                r.reason,
                len(r.inlier_points),
                at_risk=k in at_risk,
                classes=classes[k].to_dict(),
            )
            if not r.success:
                if track.map.static:
                    # No motion of the map was found this frame, so none of its matched
                    # segments': those the depth shows moved start maps of their own.
                    deferred.update(classes[k].matched)
                if k in rescued:
                    # Tracked on the dense step (or the kinematics) alone: recorded, never a
                    # keyframe or a split.
                    track.T_map_cam_last = rescued[k]
                    track.map.record_frame(meas.frame_index, meas.timestamp_ns, rescued[k])
                    by = "kinematics" if k in self.kinematics_only else "dense"
                    report.maps[k] = MapFrameReport(
                        True, f"{by} only ({r.reason})", 0, classes=classes[k].to_dict()
                    )
                    self._event(meas, f"tracking_{by}_only", map=k, reason=r.reason)
                    continue
                self._event(meas, "tracking_lost", map=k, reason=r.reason)
                continue
            track.T_map_cam_last = r.T_map_cam
            if track.map.static and track.T_map_base is None and meas.frame is not None:
                if meas.frame.T_base_cam is not None:  # robot state from this frame on
                    track.T_map_base = r.T_map_cam @ inv_T(meas.frame.T_base_cam)
            if k in at_risk:
                continue
            if classes[k].matched:
                plan = plan_split(
                    meas,
                    track.map,
                    r,
                    fr.matches,
                    classes[k].registered,
                    classes[k].matched,
                    cfg.management,
                    cfg.registration,
                    seed=cfg.seed + meas.frame_index,
                    judge=functools.partial(
                        self._judge_split,
                        meas,
                        track,
                        r,
                        dense_frame,
                        evidence.get(k),
                        camera_still,
                    ),
                    camera_moving=self._camera_moving(track, dense_frame, camera_still),
                    T_map_still=track.dense_ref.T_map_cam
                    if track.map.static and track.dense_ref is not None
                    else None,
                    alone={s: a for (j, s), a in alone_regs.items() if j == k},
                )
                if plan.deferred:
                    self._event(meas, "split_deferred", map=k, segments=plan.deferred)
                    if track.map.static:
                        deferred.update(plan.deferred)
                for rejected in plan.stationary:
                    self._event(meas, "split_rejected", map=k, **rejected)
                if cfg.management.stationary_segments_register and not track.map.static:
                    self._register_stationary(meas, k, plan, classes, evidence)
                    report.maps[k].classes = classes[k].to_dict()
                if plan.splits:
                    plans[k] = plan
                    continue
            wants_keyframe[k] = track.map.is_new_keyframe(r.T_map_cam)

        # 4. Segments no map knows (III-F): those in space the static map saw differently
        # start maps of their own; candidates for the others are the managed maps and halves.
        own = self._own_map_segments(meas, classes, evidence, deferred, camera_still)
        candidates: dict[tuple[str, int | None], list[int]] = {}
        for k in wants_keyframe:
            candidates[(k, None)] = sorted(classes[k].registered)
        for k, plan in plans.items():
            candidates[(k, DOMINANT)] = plan.registered
            for gi, g in enumerate(plan.groups):
                candidates[(k, gi)] = g.segments
        novel: dict[tuple[str, int | None], list[int]] = {}
        unknown = [s for s in novel_segments(meas, classes.values()) if s not in own]
        for a in assign_novel(meas, unknown, candidates):
            if a.target is None:
                self._event(meas, "novel_segment_unassigned", segment=a.segment)
                continue
            novel.setdefault(a.target, []).append(a.segment)
            self._event(
                meas,
                "novel_segment_assigned",
                segment=a.segment,
                map=a.target[0],
                half=_half_name(a.target[1]),
                distance_m=round(a.distance_m, 4),
            )

        # 5. Splits, keyframes, tracking, maps of their own.
        children: dict[str, list[int]] = {}
        for k, plan in plans.items():
            made = self._split(
                meas, self.maps[k], regs[k], plan, novel, foreign[k], report, classes
            )
            children.update({c.map.id: c.segments for c in made})
        for k, want in wants_keyframe.items():
            track, r = self.maps[k], regs[k].result
            extra = novel.get((k, None), [])
            segs = sorted(classes[k].registered | set(extra))
            # Segments registered by depth alone ride along; they never make a keyframe.
            by_keypoints = (classes[k].registered - classes[k].dense) or extra
            if (want or extra) and segs and by_keypoints:
                # Segments registered by depth alone add their clouds, not their few points
                # (nor planes: they took no part in the registration).
                kf = track.map.add_keyframe(
                    meas, r, segs, exclude_points=foreign[k], clouds_only=classes[k].dense
                )
                track.map.optimize()
                report.maps[k].keyframe = True
                self._event(
                    meas, "keyframe_added", map=k, keyframe=kf, segments=segs, novel_segments=extra
                )
            else:
                self._track_frame(track, meas, r)
        for k in regs:  # in map order: deterministic
            if k in at_risk and regs[k].result.success:
                self._track_frame(self.maps[k], meas, regs[k].result)
        for s_id, ev in own.items():
            children[self._own_map(meas, s_id, ev, regs)] = [s_id]

        report.timing_ms["mapping"] = (time.perf_counter() - t) * 1e3
        after = self._after_management(classes, novel, children)
        if cfg.mapping.carve_models and meas.frame is not None:
            self._carve_models(meas, after, children)
        if dense_frame is not None:
            self.dense.update_references(meas, dense_frame, after, set(rescued), self.maps)
        self._remember_segments(meas, after)
        self._fill_summary(report)

    def _carve_models(
        self, meas: FrameMeasurements, after: dict, children: dict[str, list[int]]
    ) -> None:
        """Each object map that holds segments of the frame and has its pose drops the
        model points the frame sees through (``mapping.carve_models``); maps made on the
        frame wait for the next."""
        cfg = self.config.mapping
        seen_through = None
        for k, c in after.items():
            track = self.maps[k]
            if track.map.static or k in children or not c.registered:
                continue
            T_map_cam = track.map.frame_pose(meas.frame_index)  # noqa: N806
            if T_map_cam is None:
                continue
            if seen_through is None:
                seen_through = free_space_test(
                    meas.frame.depth, meas.intrinsics, cfg.carve_margin_m, cfg.carve_window_px
                )
            dropped, total = track.map.carve_model(T_map_cam, seen_through)
            if dropped:
                self._event(meas, "model_carved", map=k, dropped=dropped, points=total)

    def _pose_of_frame(
        self, k: str, regs: dict[str, FrameRegistration], rescued: dict[str, np.ndarray]
    ) -> np.ndarray | None:
        """Map ``k``'s ``T_map_cam`` of the frame: the dense step's (or the kinematics') where
        it tracked the map alone, else the registration's; None without either."""
        fr = regs.get(k)
        return rescued.get(k, fr.result.T_map_cam if fr is not None and fr.result.success else None)

    def _model_cam(
        self, k: str, regs: dict[str, FrameRegistration], rescued: dict[str, np.ndarray]
    ) -> np.ndarray:
        """Map ``k``'s model points in the frame's camera at its pose of the frame (none
        without a pose)."""
        T_map_cam = self._pose_of_frame(k, regs, rescued)  # noqa: N806
        p_map, _ = self.maps[k].map.model_points()
        if T_map_cam is None or not len(p_map):
            return np.zeros((0, 3))
        return transform_points(inv_T(T_map_cam), p_map)

    def _same_place(
        self,
        a: str,
        b: str,
        regs: dict[str, FrameRegistration],
        rescued: dict[str, np.ndarray],
    ) -> bool:
        """Whether maps ``a`` and ``b``'s models stand in one place at their poses of the
        frame (``duplicate_overlap_m``, ``duplicate_min_overlap``): two maps of one object."""
        cfg = self.config.management
        clouds = [self._model_cam(k, regs, rescued) for k in (a, b)]
        if not all(len(c) for c in clouds):
            return False
        small, big = sorted(clouds, key=len)
        d, _ = cKDTree(big).query(small, k=1, distance_upper_bound=cfg.duplicate_overlap_m)
        return bool(np.isfinite(d).mean() >= cfg.duplicate_min_overlap)

    def _hold_to_kinematics(
        self,
        meas: FrameMeasurements,
        regs: dict[str, FrameRegistration],
        rescued: dict[str, np.ndarray],
        priors: dict[str, PosePrior],
    ) -> None:
        """A map with a kinematic prior keeps a pose within its gate: a registration (or
        dense step) that left it gives way to the inliers at the prior's pose, and a frame
        nothing registers is tracked on the prior alone (``rescued``). A pose replaced so
        drops the frame's dense link (the final fusion would replay the refused step)."""
        for k, prior in priors.items():
            fr = regs.get(k)
            if fr is None:
                continue
            if fr.result.success and prior.admits(fr.result.T_map_cam):
                continue
            if k in rescued and prior.admits(rescued[k]):
                continue
            rescued.pop(k, None)
            at = register_at_pose(
                meas,
                self.maps[k].map.landmarks(),
                prior.T_map_cam,
                self.config.registration,
                matches=fr.matches,
            )
            if at.success:
                fr.result = at
            else:
                fr.result = fr.result if not fr.result.success else fr.result.rejected(at.reason)
                rescued[k] = np.array(prior.T_map_cam)
                self.kinematics_only.add(k)
            # The dense step that left the gate is not this pose's, nor a recovery's.
            self.dense.pose_replaced(self.maps[k], meas.frame_index, at)
            self._recovered.pop(k, None)

    def _checked_evidence(
        self,
        meas: FrameMeasurements,
        img: DenseImage,
        regs: dict[str, FrameRegistration],
        rescued: dict[str, np.ndarray],
        priors: dict[str, PosePrior],
    ) -> dict[str, MapEvidence]:
        """Each map's depth evidence at its pose of the frame; a pose its latest frame hardly
        agrees with (``pose_check_agreement``: a wrong consensus, planes alone fitted the
        wrong way) fails the map's registration, and the recovery's candidates are tried
        instead (those not tried yet, when the pose came from the recovery), each refined and
        checked the same way. An object map rescued by the dense step alone keeps it only
        where its evidence holds (a pushed object jumps; the camera does not). ``regs`` and
        ``rescued`` are updated."""
        cfg = self.config.management

        def measure(k: str) -> MapEvidence | None:
            T = self._pose_of_frame(k, regs, rescued)  # noqa: N806
            if T is None:
                return None
            return self.dense.evidence(meas, img, {k: T}, self.maps, cfg, set(priors)).get(k)

        evidence: dict[str, MapEvidence] = {}
        for k in list(regs):
            track = self.maps[k]
            if not (track.map.static or track.depth_tracked or k in rescued):
                continue  # keypoints carry it; measured below if a segment is contested
            ev = measure(k)
            if ev is None or ev.agreement >= cfg.pose_check_agreement or k in priors:
                # (a pose the kinematics hold is not second-guessed)
                if ev is not None:
                    evidence[k] = ev
                continue
            reason = f"pose disagrees with its latest frame (depth agreement {ev.agreement:.2f})"
            self._event(meas, "pose_rejected", map=k, agreement=round(ev.agreement, 3))
            regs[k].result = regs[k].result.rejected(reason)
            rescued.pop(k, None)
            self.dense.pose_replaced(track, meas.frame_index)
            if not self.config.registration.recovery:
                self._recovered.pop(k, None)
                continue
            _, _, untried = self._recovered.pop(k, (None, 0, None))
            for fr, how in self._candidates(meas, k) if untried is None else untried:
                one = {k: fr}
                _, again = self.dense.refine(meas, one, self.maps)
                regs[k], candidate = fr, fr.result
                if k in again:
                    rescued[k] = again[k]
                ev = measure(k)
                if ev is not None and ev.agreement >= cfg.pose_check_agreement:
                    evidence[k] = ev
                    self._recovered[k] = (how, len(candidate.inlier_points), None)
                    break
                regs[k].result = candidate.rejected(reason)
                rescued.pop(k, None)
                self.dense.pose_replaced(track, meas.frame_index)
        for k in list(rescued):
            if not self.maps[k].map.static and not (k in evidence and evidence[k].valid):
                del rescued[k]
                self.dense.pose_replaced(self.maps[k], meas.frame_index)
        self._measure_evidence = measure
        return evidence

    def _divide_shared(
        self,
        meas: FrameMeasurements,
        regs: dict[str, FrameRegistration],
        rescued: dict[str, np.ndarray],
        classes: dict[str, SegmentClasses],
        evidence: dict[str, MapEvidence],
    ) -> None:
        """Cluster segments several maps register divided between them by their models
        (:mod:`~gtsam_ip.management.divide`); then the registrations' segment counts, the
        maps' depth evidence and their classes again. ``meas``, ``classes`` and ``evidence``
        are updated."""
        cfg = self.config
        claims: dict[int, list[str]] = {}
        for k, c in classes.items():
            for s in c.registered:
                claims.setdefault(s, []).append(k)
        shared = {s: ks for s, ks in claims.items() if len(ks) > 1}
        if not shared:
            return
        models: dict[str, np.ndarray] = {}

        def model_cam(k: str) -> np.ndarray:
            if k not in models:
                models[k] = self._model_cam(k, regs, rescued)
            return models[k]

        matched = np.zeros(len(meas.points), bool)
        for fr in regs.values():
            matched[fr.result.matched_points] = True
        divided = []
        for s, ks in sorted(shared.items()):
            if meas.segment_by_id(s).kind != "cluster":
                continue
            d = divide_segment(
                meas,
                s,
                {k: model_cam(k) for k in ks},
                cfg.management.divide_min_part_fraction,
                cfg.frontend.min_segment_measurements,
                matched=matched,
                max_distance_m=cfg.management.divide_max_distance_m,
                min_matched=cfg.management.matched_threshold,
            )
            if d is not None:
                divided.append(d)
                self._event(meas, "segment_divided", by="models", **d.to_dict())
        if divided:
            self._after_division(meas, regs, classes, evidence)

    def _after_division(
        self,
        meas: FrameMeasurements,
        regs: dict[str, FrameRegistration],
        classes: dict[str, SegmentClasses],
        evidence: dict[str, MapEvidence],
    ) -> None:
        """The registrations' segment counts, the maps' depth evidence and their classes of
        a frame whose segments were divided, again."""
        for fr in regs.values():
            fr.result.per_segment = segment_counts(meas, fr.result)
        for k in list(evidence):
            ev = self._measure_evidence(k)
            if ev is None:
                del evidence[k]
            else:
                evidence[k] = ev
        classes.update(self._classify(meas, regs, evidence))

    def _divide_moved(
        self,
        meas: FrameMeasurements,
        regs: dict[str, FrameRegistration],
        classes: dict[str, SegmentClasses],
        evidence: dict[str, MapEvidence],
        dense_frame: DenseImage | None,
        camera_still: bool,
        alone: dict[tuple[str, int], RegistrationResult],
    ) -> None:
        """Matched cluster segments that hold a part that moved with a motion of its own and
        a part that held still with their map (a pushed object and a neighbour it touches)
        divided by motion (:func:`~gtsam_ip.management.divide.divide_by_motion`), where the
        segment's pixels as a whole do not confirm the motion and the moved part alone
        passes the split's tests; then the counts, evidence and classes again. ``meas``,
        ``classes`` and ``evidence`` are updated; ``alone`` gets each segment's registration
        alone (:func:`plan_split`'s ``alone``), none of a segment a division changed."""
        cfg = self.config
        mc = cfg.management
        if dense_frame is None or not mc.evidence:
            return
        per_sample = pixels_per_sample(dense_frame, mc)
        min_samples = -(-mc.evidence_min_pixels // per_sample)
        divided = []
        for track in self.maps.active():
            k, fr, ref = track.id, regs.get(track.id), track.dense_ref
            if (
                fr is None
                or not fr.result.success
                or ref is None
                or self._camera_moving(track, dense_frame, camera_still)
            ):
                continue
            r = fr.result
            unexplained = fr.matches.subset(~np.isin(fr.matches.meas_idx, r.inlier_points))
            view = None
            for s in sorted(classes[k].matched):
                if meas.segment_by_id(s).kind != "cluster":
                    continue
                view = track.map.landmarks() if view is None else view
                own = register_segments(
                    meas,
                    view,
                    [s],
                    cfg.registration,
                    seed=cfg.seed + meas.frame_index,
                    matches=unexplained,
                )
                alone[(k, s)] = own
                if not own.success or not moved_apart(meas, r, own, mc)[2]:
                    continue
                whole = dense_confirmation(
                    meas,
                    dense_frame,
                    ref.image,
                    ref.T_map_cam,
                    r.T_map_cam,
                    own.T_map_cam,
                    [s],
                    mc,
                    self.dense.depth_sigma,
                    per_sample,
                    camera_known=k in self.priors,
                )
                if whole.confirmed is not False:
                    continue  # the whole segment moved (or the frame tells too little)
                kp = np.flatnonzero(meas.points.segment == s)
                owner = np.full(len(kp), -1, np.int64)
                owner[np.isin(kp, r.inlier_points)] = 0
                owner[np.isin(kp, own.inlier_points)] = 1
                fits = motion_fits(
                    meas,
                    dense_frame,
                    ref.image,
                    [inv_T(r.T_map_cam) @ ref.T_map_cam, inv_T(own.T_map_cam) @ ref.T_map_cam],
                    [s],
                    mc,
                    self.dense.depth_sigma,
                )
                undo = before_division(meas, s)
                d = divide_by_motion(
                    meas,
                    s,
                    fits,
                    dense_frame.stride,
                    owner,
                    mc.split_confirm_intensity_ratio,
                    mc.divide_min_part_fraction,
                    min_samples,
                    cfg.frontend.min_segment_measurements,
                )
                if d is None:
                    continue
                # Kept only when the moved part passes the split's tests on its own (a
                # self-similar surface's keypoints fit a false motion by one period).
                part = [d.parts[MOVED]]
                again = register_segments(
                    meas,
                    view,
                    part,
                    cfg.registration,
                    seed=cfg.seed + meas.frame_index,
                    matches=unexplained,
                )
                if not (
                    again.success
                    and moved_apart(meas, r, again, mc)[2]
                    and self._judge_split(
                        meas, track, r, dense_frame, evidence.get(k), camera_still, part, again
                    )["split"]
                ):
                    undo.restore(meas, s)
                    continue
                # The segment's keypoints changed for every map: its registrations are stale.
                for key in [key for key in alone if key[1] == s]:
                    del alone[key]
                alone[(k, part[0])] = again
                divided.append(d)
                self._event(meas, "segment_divided", map=k, by="motion", **d.to_dict())
        if divided:
            self._after_division(meas, regs, classes, evidence)

    def _classify(
        self,
        meas: FrameMeasurements,
        regs: dict[str, FrameRegistration],
        evidence: dict[str, MapEvidence],
    ) -> dict[str, SegmentClasses]:
        """Every map's classification of the frame's segments (Algorithm 1, with its depth
        evidence where it has some)."""
        cfg = self.config.management
        return {
            k: classify_frame(meas, k, fr.result, cfg, evidence.get(k)) for k, fr in regs.items()
        }

    def _contested_evidence(
        self, classes: dict[str, SegmentClasses], evidence: dict[str, MapEvidence]
    ) -> None:
        """The evidence of maps that claim (by keypoints, or by depth) a segment another map
        claims too (for :func:`~gtsam_ip.management.contamination.resolve_by_coverage`),
        where it was not measured yet."""
        claims: dict[int, list[str]] = {}
        for c in classes.values():
            for s in c.registered | c.matched:
                claims.setdefault(s, []).append(c.map_id)
        contested = {k for owners in claims.values() if len(owners) > 1 for k in owners}
        for k in sorted(contested - set(evidence)):
            ev = self._measure_evidence(k)
            if ev is not None:
                evidence[k] = ev

    def _candidates(
        self, meas: FrameMeasurements, k: str
    ) -> Iterator[tuple[FrameRegistration, str]]:
        """The recovery's candidate registrations of the frame to map ``k``, best first, each
        with how it was found."""
        guesses = meas.beside_sift[1] if isinstance(meas.beside_sift, tuple) else {}
        track = self.maps[k]
        gate = self.gates.get(k)
        for result, matches, how in recover(
            meas,
            track,
            self.config.registration,
            self.config.seed + meas.frame_index,
            prediction(track, guesses.get(k)),
        ):
            if gate is None or gate.admits(result.T_map_cam):
                yield FrameRegistration(result, matches), how

    def _recover(self, meas: FrameMeasurements, regs: dict[str, FrameRegistration]) -> None:
        """Maps that could not register the frame try guided matching from their predicted
        pose, then relocalisation (:mod:`gtsam_ip.management.recovery`); the first candidate
        is taken (the kinematic gate and the depth evidence check it later; the rest are
        kept in ``_recovered`` for the evidence's pose check)."""
        for k, fr in regs.items():
            if not fr.result.success:
                untried = self._candidates(meas, k)
                found = next(untried, None)
                if found is not None:
                    regs[k] = found[0]
                    self._recovered[k] = (found[1], len(found[0].result.inlier_points), untried)

    def _judge_split(
        self,
        meas: FrameMeasurements,
        track: MapTrack,
        dominant: RegistrationResult,
        dense_frame: DenseImage | None,
        evidence: MapEvidence | None,
        camera_still: bool,
        segments: list[int],
        own: RegistrationResult,
    ) -> dict:
        """The split's tests of a moved group (:mod:`gtsam_ip.management.motion_test`): the
        map's pose of the frame must agree with its latest frame, the depth evidence must
        confirm the group's motion, which must differ significantly from the map's; what
        they measured, with ``split``."""
        cfg = self.config.management
        out: dict[str, Any] = {}
        ref = track.dense_ref
        if self._camera_moving(track, dense_frame, camera_still) and not (
            track.map.static and self._still_between(ref.T_map_cam, own.T_map_cam)
        ):
            # A hand-held camera's frames: a segment's own motion fitting it better is a
            # pose's error as often as a push (blur, rolling shutter); only a still camera,
            # or one the robot's kinematics place, shows objects moving. (A group of the
            # static map that held still while the map's pose moved is the scene the map
            # should have followed: the table under a pushed box that outweighed it.)
            return {"split": False, "test": "camera moving"}
        if (
            cfg.evidence
            and evidence is not None
            and not evidence.valid
            and track.id not in self.priors
        ):
            out["map_agreement"] = round(evidence.agreement, 3)
            return {"split": False, "test": "map pose", **out}
        if cfg.evidence and dense_frame is not None and ref is not None:
            conf = dense_confirmation(
                meas,
                dense_frame,
                ref.image,
                ref.T_map_cam,
                dominant.T_map_cam,
                own.T_map_cam,
                segments,
                cfg,
                self.dense.depth_sigma,
                pixels_per_sample(dense_frame, cfg),
                camera_known=track.id in self.priors,
            )
            out["depth"] = conf.to_dict()
            uninformed = conf.confirmed is None and cfg.split_uninformed_by_significance
            if not (conf.confirmed or uninformed):
                if conf.explained_at_map(cfg):
                    out["explained_at_map"] = True  # (stationary_segments_register)
                return {"split": False, "test": "depth evidence", **out}
        if cfg.split_confidence > 0:
            cov_map = pose_covariance(track.map, meas, dominant)
            cov_own = pose_covariance(track.map, meas, own)
            if cov_map is not None and cov_own is not None:
                x2 = motion_chi2(dominant.T_map_cam, cov_map, own.T_map_cam, cov_own)
                limit = chi2_threshold(cfg.split_confidence)
                out.update(chi2=round(x2, 2), chi2_limit=round(limit, 2))
                if x2 < limit:
                    return {"split": False, "test": "significance", **out}
        return {"split": True, **out}

    def _register_stationary(
        self,
        meas: FrameMeasurements,
        k: str,
        plan: SplitPlan,
        classes: dict,
        evidence: dict[str, MapEvidence],
    ) -> None:
        """Object map ``k``'s matched segments that stay with it
        (``stationary_segments_register``): those whose own motion the split's depth test
        rejected while the map's pose explains their depth (``explained_at_map``), and those
        with no motion of their own (deferred) whose depth agrees with the map's latest frame
        at its pose (:meth:`MapEvidence.agrees`, measured here if it was not yet). Not those
        another map registered."""
        cfg = self.config.management
        taken = {s for j, c in classes.items() if j != k for s in c.registered}
        c = classes[k]

        def free(segs) -> list[int]:
            return sorted(
                s for s in segs if s in c.matched and s not in taken and s not in c.changed
            )

        found = [
            s for r in plan.stationary if r.get("explained_at_map") for s in free(r["segments"])
        ]
        deferred = free(plan.deferred)
        ev = evidence.get(k)
        if deferred and ev is None and self._measure_evidence is not None:
            ev = self._measure_evidence(k)
        if ev is not None:
            found += [s for s in deferred if ev.agrees(s, cfg) and not ev.changed(s, cfg)]
        if not found:
            return
        c.matched.difference_update(found)
        c.registered.update(found)
        plan.registered = sorted(set(plan.registered) | set(found))
        plan.deferred = [s for s in plan.deferred if s not in found]
        self._event(meas, "stationary_registered", map=k, segments=sorted(found))

    def _own_map_segments(
        self,
        meas: FrameMeasurements,
        classes: dict[str, SegmentClasses],
        evidence: dict[str, MapEvidence],
        deferred: set[int],
        camera_still: bool,
    ) -> dict[int, dict]:
        """Segments that start maps of their own: in space the static map saw differently
        (an object that moved, or was revealed), registered to no map and, when they carry
        keypoints, matched to none, or matched to the static map without a motion of their
        own being found (``deferred``: an object whose keypoints look like another's);
        segment id -> the static map's evidence."""
        cfg = self.config.management
        static = self.maps.static()
        if not cfg.evidence or static is None or static.id not in evidence:
            return {}
        ev = evidence[static.id]
        if not ev.valid or not camera_still:
            return {}
        taken = set().union(*(c.registered | c.matched for c in classes.values())) - deferred
        registered = set().union(*(c.registered for c in classes.values()))
        out = {}
        for s in meas.segments:
            if s.kind == "plane" or s.id in taken or s.id in registered:
                continue
            if not ev.own_map(s.id, cfg):
                continue
            others = [c for k, c in classes.items() if k != static.id]
            if not s.ignored and not all(s.id in c.unmatched for c in others):
                continue
            if not s.ignored and s.id not in deferred and s.id not in classes[static.id].unmatched:
                continue
            out[s.id] = ev.summary(s.id)
        return out

    def _camera_moving(
        self, track: MapTrack, dense_frame: DenseImage | None, camera_still: bool
    ) -> bool:
        """Whether the split's camera test applies to the map's groups this frame: the
        evidence is on, the map has a previous frame to compare with, and the camera moved
        (``camera_still``, :meth:`_camera_still`)."""
        return (
            self.config.management.evidence
            and dense_frame is not None
            and track.dense_ref is not None
            and not camera_still
        )

    def _camera_still(
        self, regs: dict[str, FrameRegistration], rescued: dict[str, np.ndarray]
    ) -> bool:
        """Whether the camera held still in the world this frame, where depth change means an
        object moved, not a pose's error: the kinematics place it (the static map has a
        prior), or the static map's pose of this frame (registered, else tracked on the dense
        step or the prior alone) is within ``still_camera_m`` / ``_rad`` of its latest
        frame's. No static map, no latest frame or no pose of this frame: moving."""
        static = self.maps.static()
        if static is None:
            return False
        if static.id in self.priors:
            return True  # the kinematics know where the camera is
        fr = regs.get(static.id)
        now = fr.result.T_map_cam if fr is not None and fr.result.success else None
        if now is None:
            now = rescued.get(static.id)
        ref = static.dense_ref
        if ref is None or now is None:
            return False
        return self._still_between(ref.T_map_cam, now)

    def _still_between(self, a: np.ndarray, b: np.ndarray) -> bool:
        cfg = self.config.management
        dt, dr = pose_delta(a, b)
        return dt <= cfg.still_camera_m and dr <= cfg.still_camera_rad

    def _own_map(
        self,
        meas: FrameMeasurements,
        segment: int,
        evidence: dict,
        regs: dict[str, FrameRegistration],
    ) -> str:
        """A new map of one segment, the current frame its first keyframe (map frame = this
        camera frame); its id."""
        m = ObjectMap(self.maps.new_map_id(), self.config.mapping, ids=self.maps.ids)
        matched = set().union(*(set(fr.matches.meas_idx.tolist()) for fr in regs.values()))
        m.initialize(meas, segment_ids=[segment], exclude_points=matched)
        m.optimize()
        track = self.maps.add(m, meas.frame_index, np.eye(4))
        track.depth_tracked = meas.segment_by_id(segment).ignored  # too few keypoints
        self._event(
            meas,
            "map_created",
            map=m.id,
            parent=None,
            reason="moved" if evidence["occupied"] >= evidence["gone"] else "revealed",
            static=False,
            segments=[segment],
            evidence=evidence,
            point_landmarks=m.num_point_landmarks,
            plane_landmarks=m.num_plane_landmarks,
        )
        return m.id

    def _after_management(
        self, classes: dict[str, SegmentClasses], novel: dict, children: dict[str, list[int]]
    ) -> dict:
        """The frame's segments by map after this frame's splits and novel assignments: a
        split map's segments as its children took them, novel segments with their maps."""
        out = {}
        for k, c in classes.items():
            track = self.maps[k]
            if track.active:
                extra = set(novel.get((k, None), []))
                out[k] = SegmentClasses(k, c.registered | extra, c.matched, c.unmatched - extra)
        for child, segs in children.items():
            out[child] = SegmentClasses(child, registered=set(segs))
        return out

    def _track_frame(self, track: MapTrack, meas: FrameMeasurements, r) -> None:
        track.map.record_frame(meas.frame_index, meas.timestamp_ns, r.T_map_cam)
        if self.config.final_refine:
            track.inliers[meas.frame_index] = (meas.timestamp_ns, FrameInliers.of(meas, r))

    def _split(
        self,
        meas: FrameMeasurements,
        track: MapTrack,
        fr: FrameRegistration,
        plan: SplitPlan,
        novel: dict,
        foreign: set[int],
        report: FrameReport,
        classes: dict[str, SegmentClasses],
    ) -> list[SplitChild]:
        parent = track.map
        # The parent registered this frame (its dominant side's pose): recorded, so that its
        # trajectory meets its children's at the split frame.
        parent.record_frame(meas.frame_index, meas.timestamp_ns, plan.dominant.T_map_cam)
        if not np.array_equal(plan.dominant.T_map_cam, fr.result.T_map_cam):
            # The dominant side is not the frame-based registration (the support plane's
            # group took its place: the frame-based registration, and the dense step fused
            # into it, followed a pushed object): the frame's dense link holds for no side.
            self.dense.pose_replaced(track, meas.frame_index, plan.dominant)
        halves = {gi: segs for (k, gi), segs in novel.items() if k == parent.id}
        children = execute_split(
            plan,
            meas,
            parent,
            self.maps.new_map_id,
            self.maps.ids,
            halves,
            foreign,
            self.config.management,
        )
        self.maps.end(parent.id, meas.frame_index, [c.map.id for c in children])
        for c in children:
            c.map.optimize()
            child = self.maps.add(c.map, meas.frame_index, c.T_map_cam)
            if c.map.static and track.T_map_base is not None:
                # A history split keeps the parent's map frame; a plain one starts at this
                # frame's camera.
                child.T_map_base = (
                    track.T_map_base
                    if plan.mode == "history"
                    else c.T_map_cam @ inv_T(meas.frame.T_base_cam)
                    if meas.frame is not None and meas.frame.T_base_cam is not None
                    else None
                )
            if plan.mode == "history":
                child.inliers = self._inherited_frames(c.map, track.inliers)
                # Dense steps of earlier frames hold for every part (they moved together);
                # this frame's holds for the dominant side only.
                child.dense_links = {
                    f: link
                    for f, link in track.dense_links.items()
                    if f != meas.frame_index or c.role == "dominant"
                }
            if not c.keyframe and c.registration is not None:
                self._track_frame(child, meas, c.registration)
            self._event(
                meas,
                "map_created",
                map=c.map.id,
                parent=parent.id,
                reason="split",
                role=c.role,
                static=c.map.static,
                segments=c.segments,
                keyframes=len(c.map.keyframes),
                point_landmarks=c.map.num_point_landmarks,
                plane_landmarks=c.map.num_plane_landmarks,
            )
        self._event(
            meas,
            "split",
            map=parent.id,
            mode=plan.mode,
            children=[c.map.id for c in children],
            dominant=children[0].map.id,
            moved=[c.map.id for c in children[1:]],
            segments={c.map.id: c.segments for c in children},
            point_landmarks={c.map.id: c.map.num_point_landmarks for c in children},
            plane_landmarks={c.map.id: c.map.num_plane_landmarks for c in children},
            registered=plan.registered,
            matched=sorted(classes[parent.id].matched),
            tests={c.map.id: g.tests for c, g in zip(children[1:], plan.groups, strict=False)},
        )
        report.splits += 1
        if meas.frame is not None:
            self._splits.append(
                SplitSnapshot(
                    meas.frame_index,
                    parent.id,
                    [c.map.id for c in children],
                    np.array(meas.frame.rgb),
                    _segment_snapshot(meas, {parent.id: classes[parent.id]}),
                )
            )
        return children

    def _inherited_frames(self, child: ObjectMap, inliers: dict) -> dict:
        """The parent's non-keyframe frames in which the child's landmarks were seen with the
        parent; the others leave the child's trajectory (that part was not seen, or had
        already moved)."""
        own = set(child.point_landmark_ids().tolist()) | {
            -1 - j for j in child.plane_landmark_ids().tolist()
        }
        need = self.config.management.split_frame_min_inliers
        keep, drop = {}, []
        for f, (ts, inl) in inliers.items():
            seen = np.isin(inl.point_landmarks, list(own)).sum() + sum(
                -1 - int(j) in own for j in inl.plane_landmarks
            )
            if seen >= need:
                keep[f] = (ts, inl)
            else:
                drop.append(f)
        child.forget_frames(drop)
        return keep

    # ------------------------------------------------------------------ bookkeeping
    def _event(self, meas: FrameMeasurements, kind: str, **fields: Any) -> None:
        self.events.append({"frame": int(meas.frame_index), "event": kind, **fields})

    def _remember_segments(self, meas: FrameMeasurements, classes: dict) -> None:
        snap = _segment_snapshot(meas, classes)
        if self._first_segments is None:
            self._first_segments = snap
        self._last_segments = snap

    def _fill_summary(self, report: FrameReport) -> None:
        static = self.maps.static()
        static_id = None if static is None else static.id
        if static is not None and static_id not in report.maps:
            static_id = static.map.parent  # the static map split on this frame: its parent's
        order = [static_id] if static_id in report.maps else []
        order += [k for k in report.maps if k not in order]
        for k in order:
            mr = report.maps[k]
            if mr.registered:
                report.registered, report.map_id, report.num_inliers = True, k, mr.num_inliers
                report.T_map_cam = self.maps[k].map.frame_pose(report.frame_index)
                break
        else:
            reasons = {k: mr.reason for k, mr in report.maps.items()}
            if len(reasons) == 1:
                report.reason = next(iter(reasons.values()))
            else:
                report.reason = "; ".join(f"map {k}: {v}" for k, v in reasons.items()) or None
        report.keyframe = any(mr.keyframe for mr in report.maps.values()) or report.splits > 0

    def close(self) -> None:
        """Stop the front end's worker thread."""
        self.frontend.close()

    def finish(self, frames_total: int) -> RunResult:
        """Final optimisation (and refinement) of every map; the result of the run."""
        for track in self.maps.tracks():
            track.map.optimize()
            if self.config.final_refine and track.inliers:
                refine_frames(
                    track.map,
                    track.inliers,
                    self.config.registration,
                    self.config.management.min_refine_inliers,
                )
            if track.dense_links:
                replay_fusion(track.map, track.dense_links, self.config.registration.dense_sigma_m)
        self.close()
        return RunResult(
            config=self.config,
            frames_total=frames_total,
            reports=self.reports,
            records=[MapRecord.of(t) for t in self.maps.tracks()],
            events=self.events,
            timestamps_ns={
                r.frame_index: r.timestamp_ns for r in self.reports if r.timestamp_ns is not None
            },
            ground_truth_T_world_cam=dict(self._gt_T_world_cam),
            splits=self._splits,
            first_segments=self._first_segments,
            last_segments=self._last_segments,
            kept_segments=dict(self._kept_segments),
            first_rgb=self._first_rgb,
            intrinsics=self._intrinsics,
            rgb_depth_offset=stamp_offset_summary(np.array(self._depth_offsets_ns, np.int64)),
            sequence_has_camera_ground_truth=bool(self._gt_T_world_cam),
        )


class PipelineView:
    """Read access to a :class:`Pipeline` right after it processed one frame: what an
    observer of the frame loop (:class:`FrameObserver`) may look at. Nothing here changes
    the pipeline; what it hands out (maps, snapshots) must be read, not modified."""

    def __init__(self, pipeline: Pipeline, report: FrameReport):
        self._pipeline = pipeline
        self.report = report

    @property
    def frame_index(self) -> int:
        return self.report.frame_index

    @property
    def tracks(self) -> list[MapTrack]:
        """Every map of the run so far in the order they were made, with its place in the
        map tree (``created_frame``, ``ended_frame`` for a map split, ``children``)."""
        return self._pipeline.maps.tracks()

    @property
    def active_maps(self) -> list[ObjectMap]:
        return [t.map for t in self._pipeline.maps.active()]

    @property
    def static_map_id(self) -> str | None:
        """The static map after this frame (a child when the static map split on it)."""
        static = self._pipeline.maps.static()
        return None if static is None else static.id

    def T_map_cam(self, map_id: str) -> np.ndarray | None:  # noqa: N802
        """This frame's camera in map ``map_id`` (its current estimate), or None when that map
        did not register the frame."""
        return self._pipeline.maps[map_id].map.frame_pose(self.frame_index)

    @property
    def segments(self) -> SegmentSnapshot | None:
        """This frame's segments after its splits and novel assignments: each segment's class
        per map and the maps it registered to; None when the frame made no segments (not
        processed, or no map could start)."""
        snap = self._pipeline._last_segments
        return snap if snap is not None and snap.frame_index == self.frame_index else None

    @property
    def splits(self) -> list[SplitSnapshot]:
        """The splits made on this frame, each with the frame's segments classified against
        the map that split (registered / matched / unmatched, ignored)."""
        return [sp for sp in self._pipeline._splits if sp.frame_index == self.frame_index]

    @property
    def events(self) -> list[dict[str, Any]]:
        """This frame's events (``events.jsonl``'s lines: maps made, keyframes, splits, novel
        segments, lost tracking), in order."""
        out = []
        for e in reversed(self._pipeline.events):
            if e["frame"] != self.frame_index:
                break
            out.append(e)
        return out[::-1]


class FrameObserver(Protocol):
    """Watches the frame loop (:func:`run_sequence`; the closed loop drives it the same way):
    ``on_frame`` after every frame, ``on_finish`` once with the result. An observer reads, it
    never changes the run (the same poses with and without one)."""

    def on_frame(self, frame: RGBDFrame | None, report: FrameReport, view: PipelineView) -> None:
        """``frame``: the frame as read (None when it could not be read); ``report``: what
        happened to it; ``view``: the pipeline's state after it."""

    def on_finish(self, result: RunResult) -> None:
        """The run's result, after the final optimisation and refinement."""


def run_sequence(
    frames: Sequence[RGBDFrame],
    config: PipelineConfig | None = None,
    *,
    max_frames: int | None = None,
    frames_total: int | None = None,
    on_frame: Callable[[FrameReport], None] | None = None,
    observer: FrameObserver | None = None,
) -> RunResult:
    """The frame loop: process ``frames[0 .. max_frames)`` in order and finish.

    ``frames`` is anything with ``len`` and integer indexing: a
    :class:`~gtsam_ip.io.source.SequenceSource` (a frame that cannot be read, a
    ``GtsamIpError``, is reported unregistered and the run goes on) or a list of frames.
    ``frames_total`` (default ``len(frames)``) is reported in the summary; ``on_frame`` is
    called with each frame's report (progress bars, benchmarks); ``observer`` (a
    :class:`FrameObserver`, e.g. :class:`gtsam_ip.viz.rerun_log.RerunWriter`) sees every
    frame with the pipeline's state, and the result.
    """
    total = len(frames) if frames_total is None else int(frames_total)
    n = len(frames) if max_frames is None else min(len(frames), int(max_frames))
    pipe = Pipeline(config)

    def read(i: int) -> RGBDFrame | GtsamIpError | None:
        if i >= n:
            return None
        try:
            return frames[i]
        except GtsamIpError as exc:
            return exc

    try:
        # One frame read ahead, so that its SIFT starts while this one is mapped.
        upcoming = read(0)
        for i in range(n):
            frame, upcoming = upcoming, read(i + 1)
            if isinstance(frame, GtsamIpError):
                report = pipe.skip(i, f"cannot read the frame: {frame}")
            else:
                ahead = upcoming if isinstance(upcoming, RGBDFrame) else None
                report = pipe.process(frame, next_frame=ahead)
            if observer is not None:
                seen = frame if isinstance(frame, RGBDFrame) else None
                observer.on_frame(seen, report, PipelineView(pipe, report))
            if on_frame is not None:
                on_frame(report)
    except BaseException:
        pipe.close()
        raise
    result = pipe.finish(total)
    if observer is not None:
        observer.on_finish(result)
    return result


# ---------------------------------------------------------------------- helpers
def _foreign_points(regs: dict[str, FrameRegistration]) -> dict[str, set[int]]:
    """Per map, the point measurements matched to OTHER maps (never added to this one)."""
    matched = {k: set(fr.matches.meas_idx.tolist()) for k, fr in regs.items()}
    every = set().union(*matched.values()) if matched else set()
    return {k: every - own for k, own in matched.items()}


def _half_name(gi: int | None) -> str:
    return "map" if gi is None else ("dominant" if gi == DOMINANT else f"moved {gi}")


def _segment_snapshot(
    meas: FrameMeasurements, classes: dict[str, SegmentClasses]
) -> SegmentSnapshot:
    registered_to: dict[int, list[str]] = {}
    per_segment: dict[int, dict[str, str]] = {}
    for k, c in classes.items():
        for s in c.registered:
            registered_to.setdefault(s, []).append(k)
        for name, segs in ((REGISTERED, c.registered), (MATCHED, c.matched)):
            for s in segs:
                per_segment.setdefault(s, {})[k] = name
        for s in c.unmatched:
            per_segment.setdefault(s, {})[k] = "unmatched"
    return SegmentSnapshot(
        meas.frame_index,
        np.asarray(meas.segment_labels, np.int32).copy(),
        {s: sorted(v) for s, v in sorted(registered_to.items())},
        per_segment,
        [s.id for s in meas.segments if s.ignored],
    )
