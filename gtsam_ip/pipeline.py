"""The SLAM pipeline: a sequence source through the front end, registration and maps.

This module joins the stages; it does no file I/O (see :mod:`gtsam_ip.outputs`).
In this version there is one map: the whole scene is one rigid body relative to
the camera (e.g. a static scene seen by a moving camera). Classification, the
contamination guard and the splitter build on :class:`Pipeline` in a later version.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gtsam_ip.config import ConfigSection, bounded, load_yaml_mapping
from gtsam_ip.errors import InputError
from gtsam_ip.eval.report import MapEvaluation, evaluate_camera_trajectory
from gtsam_ip.frontend.config import FrontendConfig
from gtsam_ip.frontend.extractor import FrontEnd
from gtsam_ip.frontend.measurements import FrameMeasurements
from gtsam_ip.mapping.config import MapConfig
from gtsam_ip.mapping.object_map import ObjectMap
from gtsam_ip.registration.config import RegistrationConfig
from gtsam_ip.registration.ransac import refine_on_inliers
from gtsam_ip.registration.register import register_frame
from gtsam_ip.registration.types import RegistrationResult
from gtsam_ip.types import RGBDFrame

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PipelineConfig(ConfigSection):
    """The whole configuration of a run; written next to every run's outputs."""

    frontend: FrontendConfig = field(default_factory=FrontendConfig)
    registration: RegistrationConfig = field(default_factory=RegistrationConfig)
    mapping: MapConfig = field(default_factory=MapConfig)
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


@dataclass
class FrameReport:
    """What happened to one frame."""

    frame_index: int
    timestamp_ns: int | None  # None for a frame that could not be read
    registered: bool
    reason: str | None = None
    map_id: str | None = None
    keyframe: bool = False
    num_points: int = 0
    num_planes: int = 0
    num_inliers: int = 0
    timing_ms: dict[str, float] = field(default_factory=dict)


@dataclass
class RunResult:
    """The outcome of a run: per-frame reports and the maps, after the final optimisation."""

    config: PipelineConfig
    frames_total: int
    reports: list[FrameReport]
    maps: list[ObjectMap]
    timestamps_ns: dict[int, int] = field(default_factory=dict)
    #: Ground-truth camera poses T_world_cam of the processed frames that had them.
    ground_truth_T_world_cam: dict[int, np.ndarray] = field(default_factory=dict)

    def evaluation(self) -> list[MapEvaluation]:
        """Errors of each static map's camera trajectory against the ground truth, if any."""
        out = []
        for m in self.maps:
            if not m.static:
                continue
            est = {i: T for i, _, T in m.trajectory()}
            ev = evaluate_camera_trajectory(m.id, est, self.ground_truth_T_world_cam)
            if ev is not None:
                out.append(ev)
        return out

    @property
    def frames_processed(self) -> int:
        return len(self.reports)

    @property
    def frames_registered(self) -> int:
        return sum(r.registered for r in self.reports)

    def timing_summary(self) -> dict[str, float]:
        """Median milliseconds per stage and per frame ("total") over the processed frames."""
        stages: dict[str, list[float]] = {}
        for r in self.reports:
            for k, v in r.timing_ms.items():
                stages.setdefault(k, []).append(v)
        return {k: round(float(np.median(v)), 3) for k, v in sorted(stages.items())}

    def summary(self, evaluation: list[MapEvaluation] | None = None) -> dict[str, Any]:
        """The ``summary.json`` document (schema in docs/outputs.md); ``evaluation`` passes
        an already computed :meth:`evaluation`."""
        if evaluation is None:
            evaluation = self.evaluation()
        return {
            "frames_total": self.frames_total,
            "frames_processed": self.frames_processed,
            "frames_registered": self.frames_registered,
            "keyframes": sum(r.keyframe for r in self.reports),
            "unregistered": [
                {"frame": r.frame_index, "reason": r.reason}
                for r in self.reports
                if not r.registered
            ],
            "maps": [
                {
                    "id": m.id,
                    "parent": m.parent,
                    "static": m.static,
                    "keyframes": len(m.keyframes),
                    "frames_registered": m.frames_registered,
                    "point_landmarks": m.num_point_landmarks,
                    "plane_landmarks": m.num_plane_landmarks,
                    "factors": dict(sorted(m.factor_counts().items())),
                }
                for m in self.maps
            ],
            "timing_ms": self.timing_summary(),
            "evaluation": [e.summary() for e in evaluation],
        }


@dataclass
class FrameInliers:
    """A frame's registration inliers, kept for the final refinement (a few kB per frame)."""

    p_cam: np.ndarray  # (I, 3) inlier point measurements
    point_landmarks: np.ndarray  # (I,) their landmark ids
    planes_cam: np.ndarray  # (Q, 4) inlier plane measurements
    plane_landmarks: np.ndarray  # (Q,) their plane landmark ids
    focal_px: float

    @classmethod
    def of(cls, meas: FrameMeasurements, reg: RegistrationResult) -> FrameInliers:
        planes = [meas.planes[int(i)].plane_cam for i in reg.inlier_planes]
        return cls(
            p_cam=meas.points.p_cam[reg.inlier_points].copy(),
            point_landmarks=np.asarray(reg.inlier_point_landmarks, dtype=np.int64).copy(),
            planes_cam=np.array(planes, dtype=float).reshape(-1, 4),
            plane_landmarks=np.asarray(reg.inlier_plane_landmarks, dtype=np.int64).copy(),
            focal_px=0.5 * (meas.intrinsics.fx + meas.intrinsics.fy),
        )


class Pipeline:
    """Single-map sparse RGB-D SLAM: feed frames in order with :meth:`process`."""

    def __init__(self, config: PipelineConfig | None = None):
        self.config = config or PipelineConfig()
        self.frontend = FrontEnd(self.config.frontend)
        self.maps: list[ObjectMap] = []
        self.reports: list[FrameReport] = []
        self._T_map_cam_last: np.ndarray | None = None
        # Registration inliers of non-keyframe frames, for the final refinement.
        self._inliers: dict[int, tuple[int, FrameInliers]] = {}
        self._gt_T_world_cam: dict[int, np.ndarray] = {}

    @property
    def map(self) -> ObjectMap | None:
        return self.maps[0] if self.maps else None

    def process(self, frame: RGBDFrame) -> FrameReport:
        """Register one frame (starting the map with the first usable one); its report.

        A frame the front end rejects (images of the wrong shape or type) is reported
        unregistered with the reason; the run goes on.
        """
        t0 = time.perf_counter()
        if frame.ground_truth is not None and frame.ground_truth.T_world_cam is not None:
            self._gt_T_world_cam[frame.index] = frame.ground_truth.T_world_cam
        try:
            meas = self.frontend.process(frame)
        except InputError as exc:
            return self.skip(frame.index, f"unusable frame: {exc}", frame.timestamp_ns)
        timing = {f"frontend_{k}": v for k, v in meas.timing_ms.items() if k != "total"}
        timing["frontend"] = meas.timing_ms.get("total", (time.perf_counter() - t0) * 1e3)
        report = FrameReport(
            frame_index=frame.index,
            timestamp_ns=frame.timestamp_ns,
            registered=False,
            num_points=len(meas.points),
            num_planes=len(meas.planes),
            timing_ms=timing,
        )
        if self.map is None:
            self._start_map(meas, report)
        else:
            self._track(meas, report)
        report.timing_ms["total"] = (time.perf_counter() - t0) * 1e3
        self.reports.append(report)
        if not report.registered:
            log.info("frame %d not registered: %s", report.frame_index, report.reason)
        return report

    def skip(self, frame_index: int, reason: str, timestamp_ns: int | None = None) -> FrameReport:
        """Report a frame that was not processed (e.g. it could not be read) as unregistered."""
        report = FrameReport(frame_index, timestamp_ns, registered=False, reason=reason)
        self.reports.append(report)
        log.info("frame %d not registered: %s", frame_index, reason)
        return report

    def _start_map(self, meas: FrameMeasurements, report: FrameReport) -> None:
        usable = [s for s in meas.segments if not s.ignored]
        if not usable or (
            len(meas.points) < self.config.registration.min_inliers and len(meas.planes) < 3
        ):
            report.reason = (
                f"cannot start a map: {len(meas.points)} point measurements and "
                f"{len(meas.planes)} planes in {len(usable)} usable segments"
            )
            return
        t = time.perf_counter()
        m = ObjectMap("m0", self.config.mapping, parent=None, static=True)
        m.initialize(meas)  # records the frame as the first keyframe, at the identity
        self.maps.append(m)
        self._T_map_cam_last = np.eye(4)
        report.registered, report.keyframe, report.map_id = True, True, m.id
        report.num_inliers = len(meas.points)
        report.timing_ms["mapping"] = (time.perf_counter() - t) * 1e3

    def _track(self, meas: FrameMeasurements, report: FrameReport) -> None:
        m = self.map
        assert m is not None
        t = time.perf_counter()
        reg = register_frame(
            meas,
            m.landmarks(),
            self.config.registration,
            seed=self.config.seed + meas.frame_index,
            T_map_cam_guess=self._T_map_cam_last,
        )
        report.timing_ms["registration"] = (time.perf_counter() - t) * 1e3
        if not reg.success:
            report.reason = reg.reason
            return
        report.registered, report.map_id = True, m.id
        report.num_inliers = len(reg.inlier_points)
        self._T_map_cam_last = reg.T_map_cam
        t = time.perf_counter()
        if m.is_new_keyframe(reg.T_map_cam):
            m.add_keyframe(meas, reg)
            m.optimize()
            report.keyframe = True
        else:
            m.record_frame(meas.frame_index, meas.timestamp_ns, reg.T_map_cam)
            if self.config.final_refine:
                self._inliers[meas.frame_index] = (meas.timestamp_ns, FrameInliers.of(meas, reg))
        report.timing_ms["mapping"] = (time.perf_counter() - t) * 1e3

    def _refine_frames(self, m: ObjectMap) -> None:
        """Re-solve the non-keyframe poses of ``m`` on their inliers, final landmarks."""
        view = m.landmarks()
        point_row = {int(j): i for i, j in enumerate(view.point_ids)}
        plane_row = {int(j): i for i, j in enumerate(view.plane_ids)}
        T_now = {i: T for i, _, T in m.trajectory()}
        for frame_index, (ts, inl) in sorted(self._inliers.items()):
            if frame_index not in T_now:
                continue
            keep = [k for k, j in enumerate(inl.point_landmarks) if int(j) in point_row]
            rows = [point_row[int(inl.point_landmarks[k])] for k in keep]
            pl_keep = [k for k, j in enumerate(inl.plane_landmarks) if int(j) in plane_row]
            planes_map = view.planes_map[[plane_row[int(inl.plane_landmarks[k])] for k in pl_keep]]
            planes_cam = inl.planes_cam[pl_keep]
            T0 = T_now[frame_index]
            # Align plane signs under the current pose (registration may match either side).
            if len(planes_cam):
                flip = np.einsum("ij,nj,ni->n", T0[:3, :3], planes_cam[:, :3], planes_map[:, :3])
                planes_map = planes_map * np.where(flip < 0, -1.0, 1.0)[:, None]
            T = refine_on_inliers(
                T0,
                inl.p_cam[keep],
                view.p_map[rows],
                planes_cam,
                planes_map,
                self.config.registration,
                inl.focal_px,
            )
            if T is not None:
                m.record_frame(frame_index, ts, T)

    def finish(self, frames_total: int) -> RunResult:
        """Final optimisation of every map; the result of the run."""
        for m in self.maps:
            m.optimize()
            if self.config.final_refine:
                self._refine_frames(m)
        self.frontend.close()
        return RunResult(
            config=self.config,
            frames_total=frames_total,
            reports=self.reports,
            maps=self.maps,
            timestamps_ns={
                r.frame_index: r.timestamp_ns for r in self.reports if r.timestamp_ns is not None
            },
            ground_truth_T_world_cam=dict(self._gt_T_world_cam),
        )


def run_sequence(
    frames: Iterable[RGBDFrame],
    frames_total: int,
    config: PipelineConfig | None = None,
    on_frame: Callable[[FrameReport], None] | None = None,
) -> RunResult:
    """Run the pipeline over ``frames`` (already limited by the caller) and finish."""
    pipe = Pipeline(config)
    for frame in frames:
        report = pipe.process(frame)
        if on_frame is not None:
            on_frame(report)
    return pipe.finish(frames_total)
