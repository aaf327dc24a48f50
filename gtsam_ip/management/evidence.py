"""Motion evidence from depth: does a segment of the current frame agree with what a map saw?

Keypoints tell a map's segments apart only where they carry enough of them (the paper's
|S| >= 20) and only when their descriptors match. Depth needs neither: with the camera's
pose in map k known for this frame (registered, rescued by the dense step, or from the
robot's kinematics), the map's latest frame (its dense reference: depth at the dense stage's
resolution, masked to the map's part of that frame) says where the map saw surfaces and,
along each pixel's ray up to them, free space. Two tests, both on lookups (no rendering):

- **current points into the reference**: every sampled pixel of the current frame with depth
  is moved into the reference camera and looked up there. Its point *agrees* when the
  reference saw a surface at the same depth (within the gate, over a small window of
  reference pixels, so that a pixel or two of misregistration on a slanted surface does not
  count as change); it *occupies* space the reference saw free when every reference depth in
  the window is farther (an object that moved in, or came in front); it tells nothing when
  the reference saw nothing there or saw a nearer surface (it was hidden then);
- **reference points into the current frame**: every sampled pixel of the reference is moved
  into the current camera; its surface is *gone* when the current frame sees farther than it
  at every pixel of the window (what stood there has left: the table where a pushed object
  stood, an object revealed behind it). It is counted for the current segment at that pixel.

Per segment this gives agreeing, occupying and gone samples (:class:`SegmentEvidence`). A
segment *changed* for the map when enough of what the map could tell about it disagrees
(``change_fraction``); it is *densely registered* to the map when nearly all of it agrees
over most of its pixels (``dense_registered_fraction``, ``dense_min_coverage``). The whole
frame's agreement says whether the map's pose can be trusted at all: a wrong pose makes
everything disagree, and such a map gives no evidence on that frame (``evidence_min_agreement``).

Depth gates: ``max(evidence_depth_m, evidence_depth_sigmas x sqrt(s(z1)^2 + s(z2)^2))`` with
``s`` the front end's depth noise model. Intensity is not used for these counts: on real
frames motion blur and exposure changed 20-70 % of the pixels of static segments between
consecutive frames (measured on TUM fr1_rpy), while depth stayed within its noise. Only the
split's confirmation (:func:`agreement`) compares intensities too, between two motions of
the same pixels (a plane sliding along itself looks the same in depth at both).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from gtsam_ip.frontend.measurements import FrameMeasurements
from gtsam_ip.geometry import inv_T
from gtsam_ip.management.config import ManagementConfig
from gtsam_ip.registration.dense import DenseImage, DepthSigma


@dataclass(frozen=True)
class SegmentEvidence:
    """One segment of the current frame against one map's reference (module docstring);
    counts of sampled pixels."""

    samples: int  # the segment's sampled pixels with depth
    agree: int  # ... whose point the reference saw at the same depth
    occupied: int  # ... whose point lies in space the reference saw free
    gone: int  # reference points seen in the segment's pixels whose surface has left

    @property
    def informed(self) -> int:
        """Samples the map could tell something about."""
        return self.agree + self.occupied + self.gone

    @property
    def coverage(self) -> float:
        return self.informed / self.samples if self.samples else 0.0

    @property
    def changed_fraction(self) -> float:
        return (self.occupied + self.gone) / self.informed if self.informed else 0.0

    @property
    def agree_fraction(self) -> float:
        return self.agree / self.informed if self.informed else 0.0

    def to_dict(self) -> dict:
        return {
            "samples": self.samples,
            "agree": self.agree,
            "occupied": self.occupied,
            "gone": self.gone,
            "changed_fraction": round(self.changed_fraction, 3),
            "coverage": round(min(self.coverage, 1.0), 3),
        }


@dataclass(frozen=True)
class MotionFit:
    """How well one motion explains a group of segments' pixels against a reference."""

    depth: SegmentEvidence  # current points into the reference (no "gone" count)
    #: Median absolute intensity difference (0-1) over the samples whose depth agrees,
    #: after removing the median difference (an exposure change); None without any.
    photometric: float | None


@dataclass
class MapEvidence:
    """A map's evidence on one frame: its reference against the frame at the map's pose."""

    map_id: str
    reference_frame: int
    #: Share of all informed samples that agree: low when the map's pose is wrong.
    agreement: float
    informed: int
    segments: dict[int, SegmentEvidence] = field(default_factory=dict)
    #: Whether the evidence counts (enough informed samples, enough of them agreeing).
    valid: bool = True
    #: Full-resolution pixels one sample stands for.
    pixels_per_sample: int = 1

    def _enough(self, e: SegmentEvidence, config: ManagementConfig) -> bool:
        return e.informed * self.pixels_per_sample >= config.evidence_min_pixels

    def changed(self, segment_id: int, config: ManagementConfig) -> bool:
        """The segment disagrees with what the map saw (it moved, or something moved off it)."""
        e = self.segments.get(segment_id)
        return (
            self.valid
            and e is not None
            and self._enough(e, config)
            and e.changed_fraction >= config.change_fraction
        )

    def agrees(self, segment_id: int, config: ManagementConfig) -> bool:
        """The segment is where the map saw it: nearly all of it agrees, over most of it."""
        e = self.segments.get(segment_id)
        return (
            self.valid
            and e is not None
            and self._enough(e, config)
            and e.coverage >= config.dense_min_coverage
            and e.agree_fraction >= config.dense_registered_fraction
        )

    def own_map(self, segment_id: int, config: ManagementConfig) -> bool:
        """The segment is in space the map saw differently, over most of it: an object that
        moved in, or one revealed (``own_map_fraction``, ``own_map_min_pixels``)."""
        e = self.segments.get(segment_id)
        if not self.valid or e is None or not e.informed:
            return False
        return (
            e.informed * self.pixels_per_sample >= config.own_map_min_pixels
            and e.coverage >= config.dense_min_coverage
            and e.changed_fraction >= config.own_map_fraction
        )

    def summary(self, segment_id: int) -> dict | None:
        e = self.segments.get(segment_id)
        return None if e is None else e.to_dict()


class _Sampled:
    """An image's sampled pixels with depth, their points, and its depth window extrema."""

    def __init__(self, img: DenseImage, step: int, window: int):
        import cv2

        v, u = _grid(img.depth.shape, step)
        z = img.depth[v, u].astype(np.float64)
        ok = z > 0
        self.u, self.v, self.z = u[ok], v[ok], z[ok]
        K = img.K  # noqa: N806
        self.p = np.stack(
            [(self.u - K[0, 2]) / K[0, 0] * self.z, (self.v - K[1, 2]) / K[1, 1] * self.z, self.z],
            axis=1,
        )
        d = img.depth.astype(np.float32)
        kernel = np.ones((2 * window + 1, 2 * window + 1), np.uint8)
        edge = cv2.BORDER_REPLICATE  # (the default border would read as a huge depth)
        lo = cv2.erode(np.where(d > 0, d, np.float32(np.inf)), kernel, borderType=edge)
        self.near = np.where(np.isfinite(lo), lo, 0.0).astype(np.float32)  # nearest in window
        self.far = cv2.dilate(d, kernel, borderType=edge)  # farthest in window
        self.depth = d
        self.K = K
        self._rgb = img.rgb
        self._grey: np.ndarray | None = None

    @property
    def grey(self) -> np.ndarray:
        """The image's grey levels (0-1), made on first use (the split's confirmation)."""
        if self._grey is None:
            rgb = self._rgb
            grey = rgb[..., 0] * 0.299 + rgb[..., 1] * 0.587 + rgb[..., 2] * 0.114
            self._grey = grey.astype(np.float32)
        return self._grey


@functools.lru_cache(maxsize=8)
def _grid(shape: tuple[int, int], step: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of the sampled pixels of an image of ``shape``."""
    h, w = shape
    v, u = np.mgrid[step // 2 : h : step, step // 2 : w : step]
    return v.ravel(), u.ravel()


def _look(img: _Sampled, p: np.ndarray):
    """Pixels of points ``p`` (camera frame of ``img``), and which fall inside."""
    h, w = img.depth.shape
    z = p[:, 2]
    front = z > 1e-3
    zs = np.where(front, z, 1.0)
    u = np.rint(img.K[0, 0] * p[:, 0] / zs + img.K[0, 2]).astype(np.int64)
    v = np.rint(img.K[1, 1] * p[:, 1] / zs + img.K[1, 2]).astype(np.int64)
    inside = front & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    return u, v, inside


def _near(
    c: _Sampled, u: np.ndarray, v: np.ndarray, shift_m: float, config: ManagementConfig
) -> np.ndarray:
    """Which of ``c``'s samples lie within the box of pixels ``(u, v)`` (where a reference's
    points land), widened by the depth window and the parallax a camera shift of
    ``shift_m`` can give points half a metre nearer or farther: all of them when the box
    covers most of the image (the static map's reference)."""
    h, w = c.depth.shape
    if len(u) == 0:
        return np.zeros(len(c.u), bool)
    margin = config.evidence_window_px + 8 + c.K[0, 0] * shift_m / 0.5
    lo_u, hi_u = u.min() - margin, u.max() + margin
    lo_v, hi_v = v.min() - margin, v.max() + margin
    if (hi_u - lo_u) * (hi_v - lo_v) > 0.5 * h * w:
        return np.ones(len(c.u), bool)
    return (c.u >= lo_u) & (c.u <= hi_u) & (c.v >= lo_v) & (c.v <= hi_v)


def _gate(z1: np.ndarray, z2: np.ndarray, config: ManagementConfig, sigma: DepthSigma):
    noise = np.sqrt(sigma(np.maximum(z1, 0.1)) ** 2 + sigma(np.maximum(z2, 0.1)) ** 2)
    return np.maximum(config.evidence_depth_m, config.evidence_depth_sigmas * noise)


def _into_reference(
    p_cur: np.ndarray,
    r: _Sampled,
    T_ref_cur: np.ndarray,  # noqa: N803
    config: ManagementConfig,
    depth_sigma: DepthSigma,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Current points ``p_cur`` (current camera frame) moved into the reference ``r`` and
    looked up in its depth window (module docstring): their reference pixels ``u``, ``v``,
    and which of them agree with what the reference saw and which occupy space it saw
    free (neither: outside the reference, nothing seen there, or hidden then)."""
    p = p_cur @ T_ref_cur[:3, :3].T + T_ref_cur[:3, 3]
    u, v, inside = _look(r, p)
    near = np.zeros(len(p), np.float32)
    far = np.zeros(len(p), np.float32)
    near[inside] = r.near[v[inside], u[inside]]
    far[inside] = r.far[v[inside], u[inside]]
    gate = _gate(near, p[:, 2], config, depth_sigma)
    seen = inside & (near > 0)
    occupied = seen & (near > p[:, 2] + gate)
    agree = seen & ~occupied & (p[:, 2] <= far + gate)
    return u, v, agree, occupied


def _sampled(img: DenseImage, config: ManagementConfig) -> _Sampled:
    key = ("evidence", config.evidence_sample_step, config.evidence_window_px)
    cache = img.cache
    if key not in cache:
        cache[key] = _Sampled(img, config.evidence_sample_step, config.evidence_window_px)
    return cache[key]


def sampled_points(img: DenseImage, config: ManagementConfig) -> np.ndarray:
    """The points (N, 3, in the image's camera) of the pixels the evidence samples in ``img``."""
    return _sampled(img, config).p


def _labels(meas: FrameMeasurements, cur: DenseImage, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The segment label at dense-image pixels (u, v): the full-resolution label at the
    block's centre pixel (the labels subsampled once per frame)."""
    full = meas.segment_labels
    key = ("labels", id(full))
    kept = cur.cache.get(key)
    # The entry holds its array alive: an id is unique only while its object lives (a
    # division that is undone drops its labels, and the next division's could get the id).
    if kept is None or kept[0] is not full:
        s = cur.stride
        h, w = cur.depth.shape
        small = np.full((h, w), -1, np.int32)
        sub = np.ascontiguousarray(full[s // 2 :: s, s // 2 :: s][:h, :w], dtype=np.int32)
        small[: sub.shape[0], : sub.shape[1]] = sub
        kept = cur.cache[key] = (full, small)
    return kept[1][v, u]


@dataclass(frozen=True)
class SampleFits:
    """Per sampled pixel of a group of segments, how each of several motions explains it
    against a reference (:func:`motion_fits`; the motion division's labels)."""

    u: np.ndarray  # (N,) dense-image columns of the samples
    v: np.ndarray  # (N,) ... rows
    agree: np.ndarray  # (M, N) bool: the sample's depth agrees at motion m
    #: (M, N) absolute intensity difference (0-1) at motion m, after removing that motion's
    #: median difference (an exposure change); NaN where the depth does not agree.
    grey: np.ndarray


def motion_fits(
    meas: FrameMeasurements,
    cur: DenseImage,
    ref: DenseImage,
    T_cur_ref: list[np.ndarray],  # noqa: N803
    segments: list[int] | set[int],
    config: ManagementConfig,
    depth_sigma: DepthSigma,
) -> SampleFits:
    """:func:`agreement`'s lookups per sample of ``segments``, at each motion of
    ``T_cur_ref`` (the current camera in the reference's, one per motion)."""
    c = _sampled(cur, config)
    r = _sampled(ref, config)
    mine = np.isin(_labels(meas, cur, c.u, c.v), list(segments))
    agree = np.zeros((len(T_cur_ref), int(mine.sum())), bool)
    grey = np.full(agree.shape, np.nan, np.float32)
    for m, T in enumerate(T_cur_ref):  # noqa: N806
        u, v, ok, _ = _into_reference(c.p[mine], r, inv_T(T), config, depth_sigma)
        agree[m] = ok
        if ok.any():
            diff = c.grey[c.v[mine][ok], c.u[mine][ok]] - r.grey[v[ok], u[ok]]
            grey[m, ok] = np.abs(diff - np.median(diff))
    return SampleFits(c.u[mine], c.v[mine], agree, grey)


def pixels_per_sample(img, config) -> int:
    """Full-resolution pixels one evidence sample of the dense image ``img`` stands for."""
    return (img.stride * config.evidence_sample_step) ** 2


def compare(
    meas: FrameMeasurements,
    cur: DenseImage,
    ref: DenseImage,
    T_cur_ref: np.ndarray,  # noqa: N803
    config: ManagementConfig,
    depth_sigma: DepthSigma,
    map_id: str = "",
    reference_frame: int = -1,
    pose_known: bool = False,
) -> MapEvidence:
    """Every segment of ``meas`` against the reference ``ref`` (a map's latest frame, masked
    to its part), the current camera at ``T_cur_ref`` from it (module docstring);
    ``pose_known``: the pose comes from the robot's kinematics, so the evidence counts
    however little of the frame agrees (a big object pushed)."""
    c = _sampled(cur, config)
    r = _sampled(ref, config)
    T_ref_cur = inv_T(T_cur_ref)  # noqa: N806
    n_labels = int(meas.segment_labels.max()) + 2 if meas.segment_labels.size else 1

    # Reference points into the current frame: is their surface gone?
    q = r.p @ T_cur_ref[:3, :3].T + T_cur_ref[:3, 3]
    uq, vq, inq = _look(c, q)

    # Current points into the reference: agree, occupy free space, or nothing. Only those
    # near where the reference's points land can find a reference depth (an object map's
    # reference is a small part of the frame): the others are left uninformed.
    lab_all = _labels(meas, cur, c.u, c.v) + 1
    near_ref = _near(c, uq[inq], vq[inq], np.linalg.norm(T_cur_ref[:3, 3]), config)
    _, _, agree, occupied = _into_reference(c.p[near_ref], r, T_ref_cur, config, depth_sigma)
    lab = lab_all[near_ref]
    seen_now = np.zeros(len(q), np.float32)
    seen_now[inq] = c.near[vq[inq], uq[inq]]
    gate_q = _gate(seen_now, q[:, 2], config, depth_sigma)
    gone = inq & (seen_now > 0) & (seen_now > q[:, 2] + gate_q)
    lab_q = np.zeros(len(q), np.int64)
    lab_q[inq] = _labels(meas, cur, uq[inq], vq[inq]) + 1

    def count(labels: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        sel = labels if mask is None else labels[mask]
        return np.bincount(sel, minlength=n_labels)

    n_all, n_agree, n_occ, n_gone = (
        count(lab_all),
        count(lab, agree),
        count(lab, occupied),
        count(lab_q, gone),
    )
    segments = {
        s.id: SegmentEvidence(*(int(n[s.id + 1]) for n in (n_all, n_agree, n_occ, n_gone)))
        for s in meas.segments
        if s.id + 1 < n_labels
    }
    informed = int(agree.sum() + occupied.sum() + gone.sum())
    agreement = float(agree.sum()) / informed if informed else 0.0
    per_sample = pixels_per_sample(cur, config)
    return MapEvidence(
        map_id,
        reference_frame,
        agreement,
        informed,
        segments,
        valid=(pose_known or agreement >= config.evidence_min_agreement)
        and informed * per_sample >= config.evidence_min_pixels,
        pixels_per_sample=per_sample,
    )


def agreement(
    meas: FrameMeasurements,
    cur: DenseImage,
    ref: DenseImage,
    T_cur_ref: np.ndarray,  # noqa: N803
    segments: list[int] | set[int],
    config: ManagementConfig,
    depth_sigma: DepthSigma,
) -> MotionFit:
    """The union of ``segments`` against the reference with the current camera at
    ``T_cur_ref`` (its current points into the reference only): how well one motion
    explains them, in depth and in intensity (the split's confirmation compares two: a
    plane sliding along itself looks the same in depth at both motions, not in
    intensity)."""
    c = _sampled(cur, config)
    r = _sampled(ref, config)
    mine = np.isin(_labels(meas, cur, c.u, c.v), list(segments))
    u, v, agree, occupied = _into_reference(c.p[mine], r, inv_T(T_cur_ref), config, depth_sigma)
    photometric = None
    if agree.any():
        diff = c.grey[c.v[mine][agree], c.u[mine][agree]] - r.grey[v[agree], u[agree]]
        photometric = float(np.median(np.abs(diff - np.median(diff))))
    depth = SegmentEvidence(int(mine.sum()), int(agree.sum()), int(occupied.sum()), 0)
    return MotionFit(depth, photometric)
