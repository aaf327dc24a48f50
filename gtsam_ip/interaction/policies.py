"""Interaction policies: from what the maps show to the next action, in order of preference.

A policy is a small object with one method, :meth:`Policy.decide`: it sees the
:class:`~gtsam_ip.interaction.perception.SceneEstimate` (the maps in the robot's base frame)
and the episode's :class:`Memory` (what it did before), and returns a :class:`Decision`: the
map to grasp, if any, and push candidates in its order of preference, each with the reason
it was chosen. The episode runner plans them in that order and executes the first the
planners accept, so a refused plan is never the end of a decision.

- ``none``: no interaction at all (the first frame's segmentation is all there is).
- ``random``: the paper's (method.md, "Interaction logic"): every hypothesis (the object
  maps and the static map's clusters alike) in random order, its model's centroid pushed
  along the potential field's direction, the angle drawn around it (sigma_p); the planner
  draws again when the motion is refused, then tries the next hypothesis.
- ``singulate``: ours. Hypotheses that probably hold several objects first (several object
  proposals, clouds touching other hypotheses, a cluster of the static map that never
  moved), then the ones that still need a push to count as singulated; a map falls back
  for each of its pushes that moved nothing. For each of a
  hypothesis' object proposals (the part that should move alone; its other proposals are
  obstacles), and for the whole of one with several (they may be one object's parts),
  ``directions`` evenly spaced directions, the hand behind the part at its
  middle or ``lateral_step_m`` to either side, ranked by the free space ahead of the moved
  part (how far it travels before it would meet another hypothesis or the support's edge,
  up to ``free_space_horizon_m``), how far from everything else it would end, whether the
  hand's start behind it and its path are free, the arm's reach, and the agreement with the
  potential field's direction; pushes like one that moved nothing or was out of reach, and
  pushes that would drive the part into another hypothesis within the push distance, come
  last. After its best ``own_candidates_first`` the paper's pushes are tried, then the
  rest. A singulated map whose grasp failed is pushed with the paper's small rotation to
  show other sides.

Both ``random`` and ``singulate`` grasp by the paper's rule: a map with at least
``grasp_min_keyframes`` keyframes, one added since it was made, is singulated. With
``grasp_after_every_push`` (the paper's experiment) they grasp every map the last push
moved instead, whatever its keyframes.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from gtsam_ip.errors import ConfigError
from gtsam_ip.interaction.config import InteractionConfig
from gtsam_ip.interaction.perception import CLUSTER, MAP, Hypothesis, SceneEstimate
from gtsam_ip.robot.push import SupportRect, potential_direction


@dataclass(frozen=True)
class PushCandidate:
    """One push to try: ``hypothesis`` (its id in the scene estimate), the contact point on
    the support (base frame; the hand starts behind it), the direction (``angle_rad`` in the
    support frame; None to draw it around the potential field's ``potential_angle_rad``),
    the turn about the target, the push's distance (None: the configured one), which of the
    hypothesis' object proposals it should move (``part``; None for all: the other
    proposals are then an obstacle like any other) and why."""

    hypothesis: str
    contact_base: np.ndarray
    angle_rad: float | None
    potential_angle_rad: float
    rotation_rad: float = 0.0
    reason: str = ""
    score: float = 0.0
    distance_m: float | None = None  # None: the configured push distance
    start_base: np.ndarray | None = None  # where the hand starts (a policy's estimate)
    part: int | None = None  # which of the hypothesis' object proposals it moves (None: all)


@dataclass(frozen=True)
class Decision:
    """What to try now: a grasp of ``grasp`` (a map id) first when set, then the pushes."""

    grasp: str | None = None
    grasp_reason: str = ""
    pushes: list[PushCandidate] = field(default_factory=list)


@dataclass
class MapMemory:
    """What the episode did with one map."""

    first_seen_frame: int
    keyframes_when_seen: int
    pushes: int = 0
    grasps_failed: int = 0
    last_pushed_frame: int | None = None
    #: A grasp is due (``grasp_after_every_push``): the map moved in the last push.
    grasp_due: bool = False
    #: The map's keyframes when its last grasp failed or found nothing to plan: the next
    #: waits for a keyframe more (the model changed: a push moved it, or a new view).
    failed_grasp_keyframes: int | None = None
    #: Pushes of the map since it last gained a keyframe (or was made, or a grasp of it
    #: failed), and its keyframes then.
    pushes_since_keyframe: int = 0
    keyframes_seen: int = 0

    def grasps_used_up(self, cfg: InteractionConfig) -> bool:
        """Whether the map failed (or found nothing to plan) ``max_grasp_attempts`` times:
        it is left alone."""
        return self.grasps_failed >= cfg.max_grasp_attempts

    def grasp_failed(self, keyframes: int) -> None:
        """A grasp of the map, then of ``keyframes`` keyframes, failed or found nothing
        to plan."""
        self.grasps_failed += 1
        self.failed_grasp_keyframes = keyframes
        self.pushes_since_keyframe = 0


@dataclass
class Memory:
    """The episode so far, as the policies may know it."""

    maps: dict[str, MapMemory] = field(default_factory=dict)
    grasped: set[str] = field(default_factory=set)
    pushes: int = 0
    #: Hand start positions (base frame) and push angles the planner found out of reach.
    unreachable: list[tuple[np.ndarray, float]] = field(default_factory=list)
    _unreachable_spots: np.ndarray | None = field(
        default=None, init=False, repr=False, compare=False
    )

    #: Pushes that moved nothing: (what was pushed, :func:`_lasting_key`; hand start, angle).
    ineffective: list[tuple[str, np.ndarray, float]] = field(default_factory=list)
    #: The last push: (hypothesis id, its centroid then, hand start, angle).
    last_push: tuple[str, np.ndarray, np.ndarray, float] | None = None
    #: Clusters of the static map pushed without a split: (where the cluster is now, base
    #: frame; how many such pushes it had).
    fruitless: list[tuple[np.ndarray, int]] = field(default_factory=list)

    def fruitless_pushes(self, h: Hypothesis, cfg) -> int:
        """The pushes of cluster ``h`` (by place: a cluster's id holds for one frame) that
        split nothing off."""
        if h.kind != CLUSTER or not self.fruitless:
            return 0
        d = [float(np.linalg.norm(c - h.centroid_base)) for c, _ in self.fruitless]
        k = int(np.argmin(d))
        return self.fruitless[k][1] if d[k] <= cfg.moved_m else 0

    def ineffective_pushes(self, h: Hypothesis) -> int:
        """The pushes of map ``h`` that moved nothing (0 for a cluster: see
        :meth:`fruitless_pushes`)."""
        if h.kind != MAP:
            return 0
        return sum(1 for k, _, _ in self.ineffective if k == h.id)

    def _note_fruitless(self, scene: SceneEstimate, centroid: np.ndarray, cfg) -> None:
        """The last push, of a cluster at ``centroid``, split nothing off: the cluster
        nearest to it within ``reborn_radius_m`` now carries its count, plus one."""
        clusters = [h for h in scene.hypotheses if h.kind == CLUSTER]
        near = _nearest(clusters, centroid, cfg.reborn_radius_m)
        if near is None:
            return
        before = 0
        kept = []
        for c, n in self.fruitless:
            if np.linalg.norm(c - centroid) <= cfg.moved_m:
                before = max(before, n)
            else:
                kept.append((c, n))
        self.fruitless = kept + [(near.centroid_base.copy(), before + 1)]

    def looks_unreachable(self, start_base: np.ndarray, angle: float, cfg) -> bool:
        """Whether a push from ``start_base`` at ``angle`` is like one found out of reach."""
        if not self.unreachable:
            return False
        # The hand starts near this one first, all at once (clutter leaves many refusals);
        # the starts as one array, made again only when a refusal was added.
        if self._unreachable_spots is None or len(self._unreachable_spots) != len(self.unreachable):
            self._unreachable_spots = np.array([spot for spot, _ in self.unreachable])
        spots = self._unreachable_spots
        d = spots - start_base
        # (a hair wider than the radius: _alike's own test decides)
        near = np.flatnonzero(np.sqrt((d * d).sum(axis=1)) < cfg.unreachable_radius_m * 1.001)
        return any(_alike(*self.unreachable[k], start_base, angle, cfg) for k in near)

    def looks_ineffective(self, h: Hypothesis, start_base: np.ndarray, angle: float, cfg) -> bool:
        """Whether a push of ``h`` from ``start_base`` at ``angle`` is like one that moved
        nothing: of the same map (a cluster: of a cluster of the same static map), the hand
        starting near that one's and pushing in a direction near its (:func:`_alike`)."""
        key = _lasting_key(h)
        return any(
            k == key and _alike(spot, a, start_base, angle, cfg) for k, spot, a in self.ineffective
        )

    def pushed(self, h: Hypothesis, start_base: np.ndarray, angle: float) -> None:
        """Note a push executed on ``h``, the hand starting at ``start_base`` (base frame)
        along ``angle``: the next :meth:`see` makes a grasp due on the maps it split off and
        checks whether it moved anything."""
        self.last_push = (h.id, h.centroid_base, np.asarray(start_base, dtype=float), float(angle))

    def _reborn(self, scene: SceneEstimate, cfg: InteractionConfig) -> str | None:
        """The map made on this frame that is the last push's target again: the pushed map
        was lost on the frame (a keypoint-poor object's map loses it when it moves; its new
        place starts another map), and this new map is the nearest to where the target was,
        within ``reborn_radius_m``; None otherwise."""
        if self.last_push is None:
            return None
        k, centroid = self.last_push[0], self.last_push[1]
        if k not in scene.lost_maps or k not in self.maps:
            return None
        new = [
            h
            for h in scene.hypotheses
            if h.kind == MAP and h.id in scene.new_maps and h.id not in self.maps
        ]
        near = _nearest(new, centroid, cfg.reborn_radius_m)
        return None if near is None else near.id

    def see(self, scene: SceneEstimate, cfg: InteractionConfig) -> None:
        """Take in a new scene estimate: maps seen for the first time, and whether the last
        push moved its hypothesis (a map by id, a cluster by a cluster where it was)."""
        pushed = self.last_push is not None
        reborn = self._reborn(scene, cfg)
        for h in scene.hypotheses:
            if h.kind == MAP and h.id not in self.maps:
                # A map made by the last push's split moved in it.
                self.maps[h.id] = MapMemory(
                    scene.frame_index, h.keyframes, grasp_due=pushed, keyframes_seen=h.keyframes
                )
                if h.id == reborn and self.last_push is not None:
                    # The pushed object's new map: its pushes without a keyframe go on.
                    before = self.maps[self.last_push[0]]
                    self.maps[h.id].pushes_since_keyframe = before.pushes_since_keyframe
            elif h.kind == MAP and h.keyframes > self.maps[h.id].keyframes_seen:
                self.maps[h.id].keyframes_seen = h.keyframes
                self.maps[h.id].pushes_since_keyframe = 0
        if self.last_push is None:
            return
        k, centroid, spot, angle = self.last_push
        self.last_push = None
        if ":" in k and not scene.new_maps:  # a cluster pushed: nothing split off
            self._note_fruitless(scene, centroid, cfg)
        for h in scene.hypotheses:
            same = h.id == k or (h.kind == CLUSTER and ":" in k and h.map_id == k.split(":")[0])
            if same and np.linalg.norm(h.centroid_base - centroid) < cfg.moved_m:
                self.ineffective.append((_lasting_key(h), spot, angle))

    def ready_to_grasp(self, scene: SceneEstimate, cfg: InteractionConfig) -> list[Hypothesis]:
        """The hypotheses :meth:`singulated` says are ready for a grasp, without those that
        touch another hypothesis (``grasp_needs_clearance``: the jaw has no room between two
        touching objects, and the model of one is not where a finger goes; the map is pushed
        on instead)."""
        return [
            h
            for h in scene.hypotheses
            if self.singulated(h, cfg)
            and not (
                cfg.grasp_needs_clearance
                and not cfg.grasp_after_every_push  # the paper's experiment grasps as it was
                and scene.neighbours(h.id)
            )
        ]

    def singulated(self, h: Hypothesis, cfg: InteractionConfig) -> bool:
        """The paper's rule: enough keyframes, one of them added since the map was made (it
        moved as one body), and grasps left to try; or (``grasp_stalled_pushes``) a map
        pushed that many times since it last gained a keyframe. With ``grasp_after_every_push`` (the
        paper's experiment): every map that moved in the last push, whatever its keyframes.
        Either way only a map that holds a segment of the latest frame: one that registered
        the frame by its keypoints while its object's segment went to another hypothesis
        would be grasped on a model the frame does not show (the other hypothesis' cloud in
        the fingers' way), and scored on no segment."""
        if h.kind != MAP or h.id in self.grasped or not h.segments:
            return False
        mem = self.maps.get(h.id)
        if cfg.grasp_after_every_push:
            return mem is not None and mem.grasp_due
        if mem is None or mem.grasps_used_up(cfg):
            return False
        if cfg.grasp_stalled_pushes and mem.pushes_since_keyframe >= cfg.grasp_stalled_pushes:
            return True  # pushed and still one map, its views adding no keyframe
        if mem.failed_grasp_keyframes is not None and h.keyframes <= mem.failed_grasp_keyframes:
            return False  # the same model that failed: push it first
        return h.keyframes >= cfg.grasp_min_keyframes and h.keyframes > mem.keyframes_when_seen


class Policy(abc.ABC):
    """Maps the scene estimate and the memory to a :class:`Decision`."""

    name = ""

    def __init__(self, config: InteractionConfig | None = None):
        self.config = config or InteractionConfig()

    @abc.abstractmethod
    def decide(self, scene: SceneEstimate, memory: Memory, rng: np.random.Generator) -> Decision:
        """The next decision; an empty one when there is nothing to do."""

    def interacts(self) -> bool:
        return True


class NoInteraction(Policy):
    """``none``: the baseline; the episode is its first frame."""

    name = "none"

    def decide(self, scene, memory, rng) -> Decision:
        return Decision()

    def interacts(self) -> bool:
        return False


class RandomPolicy(Policy):
    """``random``: the paper's rule (module docstring)."""

    name = "random"

    def decide(self, scene, memory, rng) -> Decision:
        cfg = self.config
        if scene.support is None or not scene.hypotheses:
            return Decision()
        ready = memory.ready_to_grasp(scene, cfg)
        grasp = None
        if ready:
            grasp = ready[int(rng.integers(len(ready)))].id
        order = [scene.hypotheses[i] for i in rng.permutation(len(scene.hypotheses))]
        pushes = []
        for h in order:
            target = scene.support.from_plane(scene.support.to_plane(h.centroid_base)[0])
            alpha_p, _ = potential_direction(
                target, scene.other_centroids(h), scene.support, _boundary_weight()
            )
            pushes.append(PushCandidate(h.id, target, None, alpha_p, reason="random hypothesis"))
        return Decision(grasp, _grasp_reason(cfg, memory, grasp), pushes)


class SingulatePolicy(Policy):
    """``singulate``: ours (module docstring)."""

    name = "singulate"

    def decide(self, scene, memory, rng) -> Decision:
        cfg = self.config
        support = scene.support
        if support is None or not scene.hypotheses:
            return Decision()
        ready = memory.ready_to_grasp(scene, cfg)
        ready.sort(key=lambda h: (-h.keyframes, h.id))
        grasp = ready[0].id if ready else None
        pushes: list[PushCandidate] = []
        for h in scene.hypotheses:
            if h.id == grasp:
                continue
            pushes += self._candidates(h, scene, memory, self._several_objects(h, scene, memory))
        if grasp is not None:  # after a failed grasp of it, the next push turns it
            pushes += self._candidates(scene.by_id(grasp), scene, memory, -3.0)
        pushes.sort(key=lambda p: (-p.score, p.hypothesis))
        # The paper's pushes (the potential field, angles drawn around it) after our best
        # ones, before our last resorts: the planner gets to try them within its budget.
        paper = RandomPolicy(cfg).decide(scene, memory, rng).pushes
        k = min(len(pushes), cfg.own_candidates_first)
        pushes = pushes[:k] + paper + pushes[k:]
        return Decision(grasp, _grasp_reason(cfg, memory, grasp), pushes)

    def _several_objects(self, h: Hypothesis, scene: SceneEstimate, memory: Memory) -> float:
        """How much pushing ``h`` should come first: more when it probably holds several
        objects (its proposals, touching neighbours, a cluster that never moved), less once
        it counts as singulated, and less for each of its pushes that split nothing off (a
        cluster) or moved nothing (a map)."""
        cfg = self.config
        mem = memory.maps.get(h.id)
        moved_as_one = h.kind == MAP and mem is not None and h.keyframes > mem.keyframes_when_seen
        # A map that moved as one body: its proposals are one object's parts.
        score = 0.0 if moved_as_one else cfg.several_objects_weight * (h.estimated_objects - 1)
        if h.kind == CLUSTER:
            score += cfg.unmoved_weight  # never moved: part of the whole scene's first map
            score -= cfg.fruitless_push_weight * memory.fruitless_pushes(h, cfg)
        score -= cfg.ineffective_push_weight * memory.ineffective_pushes(h)
        score += cfg.neighbour_weight * len(scene.neighbours(h.id))
        if h.kind == MAP and mem is not None and not moved_as_one:
            score += cfg.unconfirmed_weight  # it has not moved as one body yet
        if memory.singulated(h, cfg):
            score -= 3.0
        elif mem is not None and mem.grasps_used_up(cfg):
            score -= 3.0  # left alone: its grasps failed (or none could be planned)
        return score

    def _candidates(self, h: Hypothesis, scene: SceneEstimate, memory: Memory, priority: float):
        """Push candidates on ``h``: each of its object proposals (its part that should move
        alone; the others are obstacles) in ``directions`` directions, the hand behind it.
        Each scores ``priority`` (the hypothesis' urgency) plus: the free space ahead of the
        part (up to ``free_space_horizon_m``), a bonus when the part is one of several
        (a split to come), penalties when the hand's footprint does not fit behind it, when
        the hand would start beyond the arm's reach or the part end beyond easy reach, when
        a push like it was out of reach or moved nothing, and, as a last resort, when the
        part would run into another object; a little for agreeing with the potential
        field."""
        cfg = self.config
        support = scene.support
        assert support is not None
        parts = list(h.parts) if h.parts else [h.points_base]
        others = [o.solid_base for o in scene.hypotheses if o.id != h.id]
        mem = memory.maps.get(h.id)
        turn = cfg.rotation_rad if (mem is not None and mem.grasps_failed) else 0.0
        angles = np.arange(cfg.directions) * (2 * math.pi / cfg.directions)
        out = []
        groups: list[tuple[int | None, np.ndarray, list[np.ndarray]]] = [
            (k if len(parts) > 1 else None, part, [p for j, p in enumerate(parts) if j != k])
            for k, part in enumerate(parts)
        ]
        if len(parts) > 1 and cfg.push_whole:
            # The whole too: the proposals may be one object (a duck's head and body), and
            # each pushed alone would run into the others.
            groups.append((None, h.points_base, []))
        for k, part, siblings in groups:
            rest = others + siblings
            # The footprints on a grid of ``footprint_cell_m``: the geometry below needs the
            # outlines, not every point of the volumes.
            rest_xy = (
                _footprint(np.vstack([support.to_plane(p) for p in rest]), cfg.footprint_cell_m)
                if rest
                else np.zeros((0, 2))
            )
            xy = _footprint(support.to_plane(part), cfg.footprint_cell_m)
            rest_tree = cKDTree(rest_xy)  # _end_gap's, built once for the directions
            centre = xy.mean(axis=0)
            repellers = [support.from_plane(p.mean(axis=0)) for p in map(support.to_plane, rest)]
            alpha_p, _ = potential_direction(
                support.from_plane(centre),
                np.array(repellers).reshape(-1, 3),
                support,
                _boundary_weight(),
            )
            name = "whole" if k is None else f"proposal {k + 1} of {len(parts)}"
            for a in angles:
                d = np.array([math.cos(a), math.sin(a)])
                side = np.array([-d[1], d[0]])
                along, across = xy @ d, xy @ side
                rest_along, rest_across = rest_xy @ d, rest_xy @ side  # for every lane below
                free = _free_along(xy, along, across, rest_along, rest_across, d, support, cfg)
                blocked = free < cfg.min_push_distance_m
                distance = cfg.push_distance_m if blocked else min(cfg.push_distance_m, free)
                back, front = float(along.min()), float(along.max())
                mid = float(np.median(across))
                centre_along = float(np.median(along))
                gap = _end_gap(xy, rest_tree, d * distance)
                # Where across the part the hand pushes: its middle, or a little to either
                # side (away from a tall neighbour the wrist would sweep).
                span = (
                    float(across.min()) + cfg.lateral_step_m,
                    float(across.max()) - cfg.lateral_step_m,
                )
                offsets = [mid] + [mid + k * cfg.lateral_step_m for k in (-1, 1)]
                for j, u in enumerate(offsets):
                    if j and not span[0] <= u <= span[1]:
                        continue
                    start = d * (back - cfg.hand_length_m / 2) + side * u
                    start_base = support.from_plane(start)
                    off = np.abs(rest_across - u)  # the others' distances from the lane
                    start_free = _hand_fits(rest_along, off, back, cfg)
                    corridor = _corridor_clear(rest_along, off, back, front + distance, cfg)
                    score = priority
                    score += (
                        cfg.free_space_weight
                        * min(free, cfg.free_space_horizon_m)
                        / (cfg.free_space_horizon_m)
                    )
                    score += cfg.potential_weight * math.cos(a - alpha_p) - (0.1 if j else 0.0)
                    if k is not None:
                        score += 0.5  # moves one of several: a split to come
                    elif len(parts) > 1:
                        score -= cfg.whole_push_penalty  # moves them all together
                    # Where it ends: apart from everything else, or it is not singulated.
                    score += 0.5 * min(gap, cfg.end_gap_m) / cfg.end_gap_m
                    if not start_free:
                        score -= 1.0
                    if not corridor:
                        score -= 1.0  # the hand and wrist would brush a neighbour
                    if blocked:  # into another object (or off the table): a last resort
                        score -= 5.0
                    if memory.looks_unreachable(start_base, float(a), cfg):
                        score -= 3.0  # the planner found a push like it out of reach
                    if memory.looks_ineffective(h, start_base, float(a), cfg):
                        score -= 3.0  # a push like it moved nothing
                    if scene.reach_centre_base is not None:
                        far = np.linalg.norm(start_base - scene.reach_centre_base)
                        if far > cfg.max_reach_m:
                            score -= 3.0
                        end = support.from_plane(centre + d * distance)
                        far = np.linalg.norm(end - scene.reach_centre_base)
                        score -= cfg.reach_weight * max(0.0, far - cfg.comfortable_reach_m)
                    reason = f"{_kind(h)}: {name}, free space {min(free, 9.99):.2f} m"
                    reason += "" if start_free else ", hand start blocked"
                    reason += "" if corridor else ", a neighbour beside the path"
                    reason += "" if not j else ", off its middle"
                    c = d * centre_along + side * u
                    for rot in (turn, 0.0) if turn else (0.0,):
                        out.append(
                            PushCandidate(
                                h.id,
                                support.from_plane(c),
                                float(math.atan2(d[1], d[0])),
                                alpha_p,
                                rotation_rad=rot,
                                reason=reason + (f", turning {rot:.2f} rad" if rot else ""),
                                score=score + (0.1 if rot else 0.0),
                                distance_m=distance,
                                part=k,
                                start_base=start_base,
                            )
                        )
        return out


def _nearest(hypotheses: list[Hypothesis], point: np.ndarray, radius: float) -> Hypothesis | None:
    """The hypothesis whose centroid is nearest ``point`` (base frame), if within ``radius``."""
    if not hypotheses:
        return None
    near = min(hypotheses, key=lambda h: float(np.linalg.norm(h.centroid_base - point)))
    return near if np.linalg.norm(near.centroid_base - point) <= radius else None


def _alike(spot: np.ndarray, a: float, start: np.ndarray, angle: float, cfg) -> bool:
    """Two pushes alike: hand starts within ``unreachable_radius_m``, angles within
    ``unreachable_angle_rad``."""
    near = np.linalg.norm(spot - start) < cfg.unreachable_radius_m
    return bool(near and abs(math.remainder(a - angle, 2 * math.pi)) < cfg.unreachable_angle_rad)


def _lasting_key(h: Hypothesis) -> str:
    """What names ``h`` from one frame to the next: a map's id; for a cluster (its id holds
    a segment id, valid for one frame) its static map's, the clusters of one static map told
    apart by where the hand starts."""
    return h.id if h.kind == MAP else f"{h.map_id}:cluster"


def _grasp_reason(cfg: InteractionConfig, memory: Memory, grasp: str | None) -> str:
    """Why map ``grasp`` is grasped (``""`` for no grasp): :meth:`Memory.singulated`'s
    rule that took it."""
    if grasp is None:
        return ""
    if cfg.grasp_after_every_push:
        return "moved in the last push"
    mem = memory.maps[grasp]
    if cfg.grasp_stalled_pushes and mem.pushes_since_keyframe >= cfg.grasp_stalled_pushes:
        return f"singulated ({mem.pushes_since_keyframe} pushes without a new keyframe)"
    return "singulated (keyframes)"


def _kind(h: Hypothesis) -> str:
    return f"cluster {h.segments[0]} of the static map" if h.kind == CLUSTER else f"map {h.id}"


def _boundary_weight() -> float:
    from gtsam_ip.robot.config import DEFAULT_PUSH_CONFIG

    return DEFAULT_PUSH_CONFIG.boundary_weight


def _free_distance(
    moving: np.ndarray,
    others: np.ndarray,
    d: np.ndarray,
    support: SupportRect,
    cfg: InteractionConfig,
) -> float:
    """How far the points ``moving`` (plane coordinates) can travel along ``d`` before they
    come within ``neighbour_clearance_m`` of a point of ``others`` in their path, or before
    one leaves the support (its workspace margin).

    In the path means across ``d`` within the moving points' span less
    ``shear_tolerance_m`` (a neighbour side by side is slid past), and more than a cell
    (``footprint_cell_m``) ahead of the moving points' back in its own lane (lanes a cell
    wide across ``d``, each with the moving points' back and front in it and its two
    neighbours): it is met when the lane's front reaches it. A neighbour touching the part's
    back is left behind by the push, even where the two footprints overlap by a cell (models
    are not exact; the footprints are on that grid); one deeper in is in the way."""
    side = np.array([-d[1], d[0]])
    return _free_along(
        moving, moving @ d, moving @ side, others @ d, others @ side, d, support, cfg
    )


def _free_along(
    moving: np.ndarray,
    along: np.ndarray,
    across: np.ndarray,
    o_along: np.ndarray,
    o_across: np.ndarray,
    d: np.ndarray,
    support: SupportRect,
    cfg: InteractionConfig,
) -> float:
    """:func:`_free_distance` given the moving points' and the others' coordinates along
    ``d`` and across it (the caller has them for every lane of the push)."""
    from gtsam_ip.robot.config import DEFAULT_PUSH_CONFIG

    margin = DEFAULT_PUSH_CONFIG.workspace_margin_m
    front = moving[along >= along.max() - 0.01]
    edge = support.min_exit_distance(front[:: max(1, len(front) // 20)], d, margin)
    if not len(o_along):
        return edge
    clear, tol, cell = cfg.neighbour_clearance_m, cfg.shear_tolerance_m, cfg.footprint_cell_m
    path = (o_across > across.min() + tol) & (o_across < across.max() - tol)
    path &= o_along > along.min()
    if not path.any():
        return edge
    o_across, o_along = o_across[path], o_along[path]
    # The moving points' back and front per lane, a lane's with its two neighbours'.
    lane = np.floor((across - across.min()) / cell).astype(np.int64) + 1
    n = int(lane.max()) + 2
    backs, fronts = np.full(n, np.inf), np.full(n, -np.inf)
    np.minimum.at(backs, lane, along)
    np.maximum.at(fronts, lane, along)
    backs[1:-1] = np.minimum(np.minimum(backs[:-2], backs[1:-1]), backs[2:])
    fronts[1:-1] = np.maximum(np.maximum(fronts[:-2], fronts[1:-1]), fronts[2:])
    o_lane = np.clip(np.floor((o_across - across.min()) / cell).astype(np.int64) + 1, 0, n - 1)
    back, ahead = backs[o_lane], fronts[o_lane]
    met = np.isfinite(ahead) & (o_along > back + cell + 1e-9)
    if not met.any():
        return edge
    return float(min(edge, max(0.0, float(np.min(o_along[met] - ahead[met])) - clear)))


def _footprint(xy: np.ndarray, cell: float) -> np.ndarray:
    """The centres of the ``cell`` grid cells that plane points ``xy`` occupy."""
    ij = np.floor(xy / cell).astype(np.int64)
    lo = ij.min(axis=0)
    ij -= lo
    width = int(ij[:, 1].max()) + 1
    key = np.unique(ij[:, 0] * width + ij[:, 1])  # one integer per cell: a 1-D unique
    return (np.column_stack([key // width, key % width]) + lo + 0.5) * cell


def _end_gap(moving: np.ndarray, tree: cKDTree, shift: np.ndarray) -> float:
    """The smallest distance between the points ``moving`` moved by ``shift`` and the
    others' points in ``tree`` (plane coordinates); inf without others."""
    if not tree.n:
        return math.inf
    step = max(1, len(moving) // 400)
    d, _ = tree.query(moving[::step] + shift, k=1)
    return float(d.min())


def _corridor_clear(o_along: np.ndarray, o_off: np.ndarray, back: float, end: float, cfg) -> bool:
    """Whether the corridor the hand and wrist sweep (``corridor_half_width_m`` either
    side of the lane, from behind the part to where its front ends) holds none of the
    others' points, given as their coordinates along the push and distances from the lane."""
    if not len(o_along):
        return True
    along, across = o_along, o_off
    inside = (
        (along > back - cfg.hand_length_m) & (along < end) & (across < cfg.corridor_half_width_m)
    )
    return not inside.any()


def _hand_fits(o_along: np.ndarray, o_off: np.ndarray, back: float, cfg) -> bool:
    """Whether the hand's footprint fits behind the pushed part: a ``hand_length_m`` by
    ``hand_width_m`` rectangle (either way round: the planner leads with either face) just
    behind ``back`` along the push, centred on the lane, holds none of the others' points,
    given as their coordinates along the push and distances from the lane."""
    if not len(o_along):
        return True
    along, across = o_along, o_off
    gap = cfg.neighbour_clearance_m
    for length, width in (
        (cfg.hand_length_m, cfg.hand_width_m),
        (cfg.hand_width_m, cfg.hand_length_m),
    ):
        inside = (along < back) & (along > back - gap - length) & (across < width / 2 + gap / 2)
        if not inside.any():
            return True
    return False


POLICIES: dict[str, type[Policy]] = {
    p.name: p for p in (NoInteraction, RandomPolicy, SingulatePolicy)
}


def make_policy(name: str, config: InteractionConfig | None = None) -> Policy:
    """The policy named ``name`` (:data:`POLICIES`)."""
    if name not in POLICIES:
        raise ConfigError(f"policy {name!r} is not one of {', '.join(POLICIES)}")
    return POLICIES[name](config)
