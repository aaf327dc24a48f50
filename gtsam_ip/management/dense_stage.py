"""The dense stage of the frame loop: each map's sparse pose refined against its previous
frame and fused (:mod:`gtsam_ip.registration.dense`), the static map carried over frames the
sparse fit loses, and every map's next dense reference.

Per frame, the :class:`DenseStage` of a run

1. prepares the frame's dense image and aligns it, for every map with a reference and a
   previous dense step, from the map's constant-velocity guess (:meth:`DenseStage.guesses`;
   no keypoints needed, so the frame loop runs it beside SIFT);
2. after the sparse registration, fuses each registered map's sparse pose with its dense
   step, aligning again from the sparse relative motion when the guess disagrees with it,
   and tracks the static map on the dense step alone when its sparse registration failed
   (``dense_rescue``) (:meth:`DenseStage.refine`);
3. measures each map's depth evidence on the frame at the map's pose
   (:meth:`DenseStage.evidence`, :mod:`gtsam_ip.management.evidence`);
4. after map management, keeps the frame, masked to each map's part of it, as the map's
   next reference (:meth:`DenseStage.update_references`).

With the depth evidence on (``management.evidence``), an object map whose sparse
registration failed (an object with few keypoints) is rescued too (``dense_rescue``): at
rest where the camera's motion since its latest frame puts it, else from the
constant-velocity guess or, for a map whose reference has no step yet, from rest; the frame
loop keeps such a rescue only when the map's evidence then agrees (objects, unlike the
camera, jump when pushed). With ``management.depth_relocalise`` a pushed object, neither at
rest nor followed by its dense step, is looked for by depth once every lost object map had
those tries: ICP of its latest frame's points onto a segment near where it stood that no
other map took (:mod:`gtsam_ip.registration.depth_relocalise`), kept when its evidence
agrees there.

The per-map state (reference, dense links for the final replay, the sparse pose's fusion
weight) lives in the map set's :class:`~gtsam_ip.management.mapset.MapTrack`; a frame whose
pose the frame loop replaces later drops its link (:meth:`DenseStage.pose_replaced`). This
module holds no state of its own beyond its configuration.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np

from gtsam_ip.frontend.measurements import FrameMeasurements
from gtsam_ip.geometry import inv_T, pose_delta
from gtsam_ip.management import evidence as evidence_lib
from gtsam_ip.management.classify import SegmentClasses
from gtsam_ip.management.config import ManagementConfig
from gtsam_ip.management.evidence import MapEvidence
from gtsam_ip.management.mapset import (
    DenseReference,
    FrameRegistration,
    MapSet,
    MapTrack,
    kinematic_prior,
)
from gtsam_ip.registration.config import RegistrationConfig
from gtsam_ip.registration.dense import (
    DenseImage,
    DepthSigma,
    dense_image,
    fuse,
    fusion_weight,
    sparse_sigma_m,
)
from gtsam_ip.registration.dense import align as dense_align
from gtsam_ip.registration.depth_relocalise import relocalise
from gtsam_ip.registration.register import register_at_pose
from gtsam_ip.registration.types import RegistrationResult
from gtsam_ip.types import RGBDFrame


class DenseStage:
    """The dense stage of one run (module docstring); ``depth_sigma`` is the sensor's depth
    noise model (the front end's)."""

    def __init__(
        self,
        config: RegistrationConfig,
        depth_sigma: DepthSigma,
        management: ManagementConfig | None = None,
    ):
        self.config = config
        self.depth_sigma = depth_sigma
        #: With depth evidence on (``management.evidence``): object maps are rescued too, and
        #: a sparse pose the dense step cannot start from is checked against the map's latest
        #: frame before it is kept.
        self.management = management if management is not None and management.evidence else None
        #: With the kinematic prior on: static maps start their dense steps from it.
        self.kinematics = (
            management if management is not None and management.kinematic_prior else None
        )
        #: The frame's object maps found by depth (``depth_relocalise``): map -> (segment,
        #: ICP fitness, depth agreement); reset by :meth:`refine`.
        self.relocalised: dict[str, tuple[int, float, float]] = {}

    def image(self, frame: RGBDFrame) -> DenseImage:
        """The frame prepared for dense alignment."""
        cfg = self.config
        return dense_image(
            frame,
            cfg.dense_stride,
            cfg.dense_depth_edge_m,
            self.depth_sigma,
            cfg.dense_depth_edge_sigmas,
        )

    def guesses(self, frame: RGBDFrame, maps: MapSet) -> tuple[DenseImage, dict[str, np.ndarray]]:
        """The frame's dense image and, for every map with a reference and a previous dense
        step, its alignment (``T_cur_ref``) from the constant-velocity guess (for a static
        map with a kinematic prior on the frame: from the prior)."""
        cfg = self.config
        img = self.image(frame)
        out = {}
        for track in maps.active():
            ref = track.dense_ref
            prior = None
            if self.kinematics is not None:
                prior = kinematic_prior(track, frame, self.kinematics)
            if ref is None or ref.sparse_weight > cfg.dense_skip_weight:
                continue  # (a tight sparse fit is expected: no dense step)
            if prior is not None:
                start = inv_T(prior.T_map_cam) @ ref.T_map_cam
            elif ref.step is None:
                continue
            else:
                start = inv_T(ref.step)
            T = dense_align(ref.image, img, start, self.for_step(start), self.depth_sigma)  # noqa: N806
            if T is not None:
                out[track.id] = T
        return img, out

    def for_step(self, T_cur_ref: np.ndarray) -> RegistrationConfig:  # noqa: N803
        """The dense stage's settings for an alignment started from ``T_cur_ref``: with a
        large step (``dense_large_step_m`` / ``_rad``: fast motion, a low frame rate) one
        coarser pyramid level and a correction gate of ``dense_large_step_gate`` times the
        step, so that a start a few degrees off is still within reach."""
        cfg = self.config
        dt, dr = pose_delta(T_cur_ref, np.eye(4))
        if dt <= cfg.dense_large_step_m and dr <= cfg.dense_large_step_rad:
            return cfg
        return dataclasses.replace(
            cfg,
            dense_levels=min(cfg.dense_levels + 1, 4),
            dense_max_correction_m=max(cfg.dense_max_correction_m, cfg.dense_large_step_gate * dt),
            dense_max_correction_rad=max(
                cfg.dense_max_correction_rad, cfg.dense_large_step_gate * dr
            ),
        )

    def frame_image(self, meas: FrameMeasurements) -> tuple[DenseImage, dict[str, np.ndarray]]:
        """The dense image and guesses :meth:`guesses` made beside SIFT, or the image made now
        (and no guesses) when the front end ran without it."""
        if isinstance(meas.beside_sift, tuple):
            return meas.beside_sift
        return self.image(meas.frame), {}

    def refine(
        self, meas: FrameMeasurements, regs: dict[str, FrameRegistration], maps: MapSet
    ) -> tuple[DenseImage, dict[str, np.ndarray]]:
        """Fuse each registered map's sparse pose with its dense step (the module docstring
        of :mod:`gtsam_ip.registration.dense`; ``regs[k].result`` takes the fused pose);
        returns the frame's dense image and the poses of the maps rescued by the dense step
        alone (``dense_rescue``: the static map, whose sparse registration failed, from the
        constant-velocity guess's alignment; with the depth evidence on, object maps too, see
        the module docstring).

        The alignment ran beside SIFT from the constant-velocity guess; when it disagrees
        with the sparse relative motion beyond the correction gate (a push, a jerk), it runs
        again from the sparse one. The current image is not masked: the reference is (to the
        map's segments when it was taken), and pixels that moved since fail the depth test.
        """
        cfg = self.config
        img, guessed = self.frame_image(meas)
        rescued: dict[str, np.ndarray] = {}
        self.relocalised = {}
        objects_lost: list[str] = []
        for k, fr in regs.items():
            track, r = maps[k], fr.result
            ref = track.dense_ref
            if ref is None:
                continue
            if not r.success:
                if self.management is not None and not track.map.static:
                    objects_lost.append(k)  # after the static map: it gives their start
                    continue
                T_cur_ref = guessed.get(k)  # noqa: N806
                if cfg.dense_rescue and track.map.static and T_cur_ref is not None:
                    self._rescue(meas, track, T_cur_ref, rescued)
                continue
            sigma = sparse_sigma_m(r.diagnostics.get("inlier_rmse_m"), len(r.inlier_points))
            track.sparse_weight = fusion_weight(sigma, cfg.dense_sigma_m)
            if track.sparse_weight > cfg.dense_skip_weight:
                continue  # the sparse fit is tight: the dense step would not move it
            T_sparse = inv_T(r.T_map_cam) @ ref.T_map_cam  # noqa: N806 - T_cur_ref
            T_guess = guessed.get(k)  # noqa: N806
            T_cur_ref = T_guess  # noqa: N806
            if T_guess is None or not agree(T_guess, T_sparse, cfg):
                T_cur_ref = dense_align(  # noqa: N806
                    ref.image, img, T_sparse, self.for_step(T_sparse), self.depth_sigma
                )
                if T_guess is not None and self.management is not None:
                    # The guess and the sparse pose disagree (a jerk, or a wrong consensus):
                    # the map's latest frame tells which to follow.
                    T_cur_ref = self._better(meas, img, ref, T_sparse, T_cur_ref, T_guess)  # noqa: N806
            if T_cur_ref is not None and not agree(T_cur_ref, T_sparse, cfg):
                # The sparse consensus is wrong (the map's latest frame agrees with the dense
                # step, not with it): the frame's inliers at the dense step's pose instead.
                fr.result = register_at_pose(
                    meas,
                    track.map.landmarks(),
                    ref.T_map_cam @ inv_T(T_cur_ref),
                    cfg,
                    matches=fr.matches,
                )
                r = fr.result
                if not r.success:
                    T_ref_cur = inv_T(T_cur_ref)  # noqa: N806
                    rescued[k] = ref.T_map_cam @ T_ref_cur
                    track.dense_links[meas.frame_index] = (ref.frame_index, T_ref_cur, np.inf)
                    track.sparse_weight = 0.0
                    continue
                sigma = sparse_sigma_m(r.diagnostics.get("inlier_rmse_m"), len(r.inlier_points))
                track.sparse_weight = fusion_weight(sigma, cfg.dense_sigma_m)
            if T_cur_ref is None:
                continue
            T_ref_cur = inv_T(T_cur_ref)  # noqa: N806
            fused = fuse(ref.T_map_cam @ T_ref_cur, r.T_map_cam, sigma, cfg.dense_sigma_m)
            track.dense_links[meas.frame_index] = (ref.frame_index, T_ref_cur, sigma)
            fr.result = dataclasses.replace(r, T_map_cam=fused)
        # Lost object maps: each at rest or by its dense step first, then (by depth) the
        # pushed ones, on segments no other map has taken.
        claimed: set[int] = set()
        pending = []
        for k in objects_lost if cfg.dense_rescue else []:
            start, agreeing = self._rescue_object(
                meas, img, maps[k], regs, rescued, guessed.get(k), maps
            )
            claimed |= agreeing
            if start is not None:
                pending.append((k, start))
        if pending:
            # The segments a registered map holds by its keypoints (the lost ones have none).
            claimed |= {
                s
                for fr in regs.values()
                if fr.result.success
                for s, c in fr.result.per_segment.items()
                if c.num_inliers >= self.management.min_registered_inliers
            }
        for k, start in pending:
            T_cur_ref, agreeing = self._relocalise_by_depth(meas, img, maps[k], start, claimed)  # noqa: N806
            if T_cur_ref is not None:
                self._rescue(meas, maps[k], T_cur_ref, rescued)
                claimed |= agreeing
        return img, rescued

    def pose_replaced(
        self, track: MapTrack, frame_index: int, result: RegistrationResult | None = None
    ) -> None:
        """The frame's pose in ``track``'s map was replaced after :meth:`refine` (held to the
        kinematic gate, rejected by the depth, given up): the frame's dense link goes, or the
        final fusion would bring back the pose that was refused; the sparse weight becomes
        the new pose's, ``result``'s fit alone (no dense step is fused into it), or 0 when
        no sparse fit holds the frame (the prior alone, or no pose)."""
        track.dense_links.pop(frame_index, None)
        if result is None or not result.success:
            track.sparse_weight = 0.0
            return
        sigma = sparse_sigma_m(result.diagnostics.get("inlier_rmse_m"), len(result.inlier_points))
        track.sparse_weight = fusion_weight(sigma, self.config.dense_sigma_m)

    def _rescue(self, meas, track, T_cur_ref, rescued) -> None:  # noqa: N803
        """Track the map on its dense step alone (``T_cur_ref`` from its latest frame)."""
        ref = track.dense_ref
        T_ref_cur = inv_T(T_cur_ref)  # noqa: N806
        rescued[track.id] = ref.T_map_cam @ T_ref_cur
        track.dense_links[meas.frame_index] = (ref.frame_index, T_ref_cur, np.inf)
        track.sparse_weight = 0.0

    def _rescue_object(
        self, meas, img, track, regs, rescued, guess, maps
    ) -> tuple[np.ndarray | None, set[int]]:
        """An object map the sparse registration lost (few keypoints): if it is where the
        camera's motion since its latest frame puts it (objects rest between pushes: the
        static map's motion, else the constant-velocity guess, else none), that pose;
        else its dense step from there, when its evidence then agrees (with
        ``depth_relocalise`` on). Returns the pose at rest (``T_cur_ref``) when neither
        holds and the object may be looked for by depth (:meth:`_relocalise_by_depth`),
        else None; and the segments a rescue's evidence agrees with."""
        ref = track.dense_ref
        start = self._at_rest(meas, track, regs, rescued, maps)
        if start is None:
            start = (
                guess if guess is not None else (np.eye(4) if ref.step is None else inv_T(ref.step))
            )
        m = self.management
        fit = evidence_lib.compare(meas, img, ref.image, start, m, self.depth_sigma)
        if fit.valid and fit.agreement >= m.dense_registered_fraction:
            self._rescue(meas, track, start, rescued)
            return None, _agreeing(fit, m)
        T_cur_ref = dense_align(  # noqa: N806
            ref.image, img, start, self.for_step(start), self.depth_sigma, small=True
        )
        if T_cur_ref is not None and m.depth_relocalise:
            fit = evidence_lib.compare(meas, img, ref.image, T_cur_ref, m, self.depth_sigma)
            if not (fit.valid and fit.agreement >= m.depth_relocalise_agreement):
                T_cur_ref = None  # noqa: N806 - the step from rest missed: the object moved
        if T_cur_ref is not None:
            self._rescue(meas, track, T_cur_ref, rescued)
            return None, _agreeing(fit, m) if m.depth_relocalise else set()
        return (start if m.depth_relocalise else None), set()

    def _relocalise_by_depth(
        self, meas, img, track, start, taken
    ) -> tuple[np.ndarray | None, set[int]]:
        """``T_cur_ref`` of a pushed object map found by depth alone
        (:mod:`gtsam_ip.registration.depth_relocalise`) from ``start`` (the object at rest):
        the best candidate whose evidence agrees (``depth_relocalise_agreement``), and the
        segments it agrees with there; None when none does. The segments in ``taken``
        (another map registers them by keypoints, or a rescued map's evidence agrees with
        them) are not tried."""
        m = self.management
        ref = track.dense_ref
        p_ref = evidence_lib.sampled_points(ref.image, m)
        p_rest = p_ref @ start[:3, :3].T + start[:3, 3]
        clouds = [
            (s.id, meas.segment_clouds[s.id][0])
            for s in meas.segments
            if s.kind != "plane" and s.id not in taken and s.id in meas.segment_clouds
        ]
        found = relocalise(
            p_rest,
            clouds,
            radius_m=m.depth_relocalise_radius_m,
            coarse_m=m.depth_relocalise_coarse_m,
            fine_m=m.depth_relocalise_fine_m,
            min_fitness=m.depth_relocalise_fitness,
            min_coverage=m.depth_relocalise_coverage,
            voxel_m=m.depth_relocalise_voxel_m,
            max_candidates=m.depth_relocalise_candidates,
            threads=self.config.dense_threads,
        )
        for c in found:
            T_cur_ref = c.M_cur @ start  # noqa: N806
            fit = evidence_lib.compare(meas, img, ref.image, T_cur_ref, m, self.depth_sigma)
            if fit.valid and fit.agreement >= m.depth_relocalise_agreement:
                self.relocalised[track.id] = (c.segment, c.fitness, fit.agreement)
                return T_cur_ref, _agreeing(fit, m) | {c.segment}
        return None, set()

    @staticmethod
    def _at_rest(meas, track, regs, rescued, maps) -> np.ndarray | None:
        """``T_cur_ref`` of an object map whose object did not move since its latest frame:
        the camera's motion over those frames, from the static map's poses of both."""
        static = maps.static()
        if static is None or static.id == track.id:
            return None
        fr = regs.get(static.id)
        now = rescued.get(static.id)
        if now is None and fr is not None and fr.result.success:
            now = fr.result.T_map_cam
        then = static.map.frame_pose(track.dense_ref.frame_index)
        if now is None or then is None:
            return None
        return inv_T(now) @ then  # the static scene's T_cur_ref, the object's at rest

    def _better(
        self,
        meas: FrameMeasurements,
        img: DenseImage,
        ref: DenseReference,
        T_sparse: np.ndarray,  # noqa: N803
        T_from_sparse: np.ndarray | None,  # noqa: N803
        T_guess: np.ndarray,  # noqa: N803
    ) -> np.ndarray | None:
        """The alignment (``T_cur_ref``) to follow when the constant-velocity guess and the
        sparse pose disagree: the one started from the sparse pose, unless the map's latest
        frame agrees with the guess better (by ``evidence_pose_margin``) than with it, or,
        when it failed, than with the sparse pose itself."""
        m = self.management

        def agreement(T):  # noqa: N803
            return evidence_lib.compare(meas, img, ref.image, T, m, self.depth_sigma).agreement

        rival = T_sparse if T_from_sparse is None else T_from_sparse
        if agreement(T_guess) >= agreement(rival) + m.evidence_pose_margin:
            return T_guess
        return T_from_sparse

    def evidence(
        self,
        meas: FrameMeasurements,
        img: DenseImage,
        poses: Mapping[str, np.ndarray],
        maps: MapSet,
        config: ManagementConfig,
        known: set[str] | frozenset = frozenset(),
    ) -> dict[str, MapEvidence]:
        """Each map's depth evidence on the frame: its reference against ``img`` with the
        camera at ``poses[k]`` (``T_map_cam`` of the maps that have a pose this frame;
        ``known``: the maps whose pose the robot's kinematics hold)."""
        out = {}
        for k, T in poses.items():  # noqa: N806
            ref = maps[k].dense_ref
            if ref is None:
                continue
            out[k] = evidence_lib.compare(
                meas,
                img,
                ref.image,
                inv_T(T) @ ref.T_map_cam,
                config,
                self.depth_sigma,
                map_id=k,
                reference_frame=ref.frame_index,
                pose_known=k in known,
            )
        return out

    def update_references(
        self,
        meas: FrameMeasurements,
        img: DenseImage,
        after: Mapping[str, SegmentClasses],
        rescued: set[str],
        maps: MapSet,
    ) -> None:
        """Every map that took part in this frame (or was tracked on the dense step alone)
        keeps it as its next dense reference; ``after`` holds the frame's segments by map
        after this frame's splits and novel assignments."""
        for k, c in after.items():
            track = maps[k]
            T = track.map.frame_pose(meas.frame_index)  # noqa: N806
            if not track.active or T is None or not (c.registered or k in rescued):
                continue
            mask = reference_mask(meas, img, k, after, maps)
            old = track.dense_ref
            step = None if old is None else inv_T(old.T_map_cam) @ T
            track.dense_ref = DenseReference(
                meas.frame_index, img.masked(mask), T, step, track.sparse_weight
            )


def _agreeing(fit: MapEvidence, config: ManagementConfig) -> set[int]:
    """The segments ``fit`` says are where the map saw them."""
    return {s for s in fit.segments if fit.agrees(s, config)}


def reference_mask(
    meas: FrameMeasurements,
    img: DenseImage,
    k: str,
    classes: Mapping[str, SegmentClasses],
    maps: MapSet,
) -> np.ndarray:
    """The pixels map ``k`` is aligned on: an object map its registered segments; the
    static map everything but the segments other maps registered and its own matched
    ones (the parts that moved), so that pixels no segment holds (far background) and
    segments no map knows yet help it."""
    s = img.stride
    h, w = img.depth.shape
    labels = meas.segment_labels[s // 2 :: s, s // 2 :: s][:h, :w]
    if not maps[k].map.static:
        return np.isin(labels, list(classes[k].registered))
    others = set().union(*(c.registered for j, c in classes.items() if j != k))
    return ~np.isin(labels, list(others | set(classes[k].matched)))


def agree(a: np.ndarray, b: np.ndarray, cfg: RegistrationConfig) -> bool:
    """Whether two estimates of one motion agree within the dense stage's correction gate."""
    dt, dr = pose_delta(a, b)
    return dt <= cfg.dense_max_correction_m and dr <= cfg.dense_max_correction_rad
