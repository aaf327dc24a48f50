"""One episode of the closed loop: perceive, decide, plan, act, until the table is cleared,
the push budget is spent or nothing is left that can be planned.

The runner composes three parts that never reach past each other: the environment
(:class:`~gtsam_ip.interaction.env.TabletopEnv`: actions in, observations out), the
perception (:class:`~gtsam_ip.pipeline.Pipeline`: frames in, maps out) and a policy
(:mod:`gtsam_ip.interaction.policies`: the maps' view in, a decision out). Between a frame
and the action it leads to (``decision_ms``, the figure the paper's 2 s between
interactions compares with) it runs: the pipeline on the frame, the scene estimate, the
policy, and the planners over the policy's candidates in its order until one is accepted.
Grasps are planned on the map's model (completed by its mirror image unless configured
otherwise), proposals by a :class:`~gtsam_ip.grasping.base.GraspDetector`, tried with IK in
rank order against the support and every hypothesis' volume (the target's touched only by
the hand on its way in).

An episode ends (``end_reason``) when no object hypothesis is left after a grasp
(:data:`END_CLEARED`) or there was none to begin with (:data:`END_NO_HYPOTHESIS`), the
static map has no support plane (:data:`END_NO_SUPPORT`), the push budget is spent
(:data:`END_BUDGET`), nothing is left that the planners accept (:data:`END_NOTHING`),
after ``max_interactions`` (:data:`END_LIMIT`), or at once for the ``none`` policy
(:data:`END_NO_INTERACTION`).

Every decision is logged as :class:`Interaction` records (``interactions.jsonl``). Ground
truth enters only at the :class:`Scorer` (which object a map held, whether a grasp lifted
it), from the frames' ground truth the environment records for scoring and the bag; with
``record_truth=False`` an episode runs without any (the simulator still carries off what
the closed fingers hold: :meth:`~gtsam_ip.interaction.env.TabletopEnv.grasp`).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gtsam_ip.eval.discovery import KEPT_VIEW_PREFIX
from gtsam_ip.grasping.antipodal import AntipodalGrasps
from gtsam_ip.grasping.base import GraspCandidate, GraspDetector
from gtsam_ip.grasping.completion import mirror_completion
from gtsam_ip.grasping.gripper import fetch_gripper
from gtsam_ip.interaction.config import InteractionConfig
from gtsam_ip.interaction.env import TabletopEnv
from gtsam_ip.interaction.perception import MAP, Hypothesis, SceneEstimate, estimate_scene
from gtsam_ip.interaction.policies import MapMemory, Memory, Policy, PushCandidate
from gtsam_ip.pipeline import FrameObserver, Pipeline, PipelineConfig, PipelineView
from gtsam_ip.registration.types import MotionGate
from gtsam_ip.results import RunResult
from gtsam_ip.robot.push import COLLISION, UNREACHABLE, Obstacle, PushPlanner
from gtsam_ip.types import ROBOT_MASK_VALUE, RGBDFrame

log = logging.getLogger(__name__)

#: Why an episode ended (module docstring).
END_CLEARED = "every object hypothesis grasped"
END_NO_HYPOTHESIS = "no object hypothesis on the support"
END_BUDGET = "push budget spent"
END_NOTHING = "nothing left that can be planned"
END_NO_INTERACTION = "the policy does not interact"
END_LIMIT = "interaction limit reached"
END_NO_SUPPORT = "no support plane in the static map"


@dataclass
class Interaction:
    """One line of ``interactions.jsonl``: an action executed, or one the planners refused
    (``outcome`` "refused", nothing moved)."""

    kind: str  # "push" or "grasp"
    map: str  # the map (a cluster's static map) acted on
    hypothesis: str
    frame: int  # the frame the decision was made on
    decision_ms: float
    outcome: str  # "done", "refused", "failed" (a grasp that did not hold)
    reason: str = ""
    candidates_tried: int = 0
    refusals: dict[str, int] = field(default_factory=dict)
    duration_s: float = 0.0  # simulated time of the motion
    wall_s: float = 0.0  # wall time from the decision's frame to the next frame
    details: dict[str, Any] = field(default_factory=dict)
    success: bool | None = None  # grasps: the scorer's verdict
    rank: int | None = None  # grasps: the executed candidate's rank
    score: float | None = None
    keyframes: int | None = None  # grasps: the map's keyframes when it was attempted
    object: str | None = None  # scoring: the ground-truth object the map mostly shows
    timing_ms: dict[str, float] = field(default_factory=dict)  # the decision's stages

    def to_dict(self) -> dict[str, Any]:
        d = {
            "kind": self.kind,
            "map": self.map,
            "hypothesis": self.hypothesis,
            "frame": self.frame,
            "decision_ms": round(self.decision_ms, 2),
            "outcome": self.outcome,
            "reason": self.reason,
            "candidates_tried": self.candidates_tried,
            "refusals": dict(self.refusals),
            "duration_s": round(self.duration_s, 3),
            "wall_s": round(self.wall_s, 3),
            "timing_ms": {k: round(v, 2) for k, v in self.timing_ms.items()},
        }
        if self.kind == "grasp":
            d.update(
                success=self.success,
                rank=self.rank,
                score=None if self.score is None else round(self.score, 4),
                keyframes=self.keyframes,
            )
        if self.object is not None:
            d["object"] = self.object
        d.update(self.details)
        return d


@dataclass
class GraspRecord:
    """A grasp's top candidates (for the report's pictures), the executed one among them:
    ``chosen`` is its rank (an index into ``candidates``), None when none was reachable."""

    frame: int
    map: str
    points_base: np.ndarray
    candidates: list[GraspCandidate]
    chosen: int | None
    T_base_cam: np.ndarray  # noqa: N815
    success: bool | None


@dataclass
class EpisodeResult:
    """What an episode produced."""

    scene: str
    policy: str
    seed: int
    run: RunResult
    interactions: list[Interaction]
    frames: list[RGBDFrame]
    end_reason: str
    grasps: list[GraspRecord] = field(default_factory=list)
    objects: list = field(default_factory=list)  # ground-truth ObjectInfo (scoring, the bag)
    renderer: str = ""
    wall_s: float = 0.0
    #: The maps the robot grasped and took away (retired as ``grasped``), as it knows them.
    grasped_maps: list[str] = field(default_factory=list)
    #: Ground truth (scoring; empty without it): the objects that fell off the table.
    objects_fallen: list[str] = field(default_factory=list)

    @property
    def pushes(self) -> int:
        return sum(i.kind == "push" and i.outcome == "done" for i in self.interactions)

    @property
    def grasps_attempted(self) -> int:
        return sum(i.kind == "grasp" and i.outcome != "refused" for i in self.interactions)

    @property
    def grasps_succeeded(self) -> int:
        return sum(i.kind == "grasp" and bool(i.success) for i in self.interactions)

    def summary(self) -> dict[str, Any]:
        executed = [i for i in self.interactions if i.outcome != "refused"]
        lat = [i.decision_ms for i in self.interactions]
        wall = [i.wall_s for i in executed]
        return {
            "scene": self.scene,
            "policy": self.policy,
            "seed": self.seed,
            "end_reason": self.end_reason,
            "frames": len(self.frames),
            "pushes": self.pushes,
            "pushes_refused": sum(
                i.kind == "push" and i.outcome == "refused" for i in self.interactions
            ),
            "grasps_attempted": self.grasps_attempted,
            "grasps_succeeded": self.grasps_succeeded,
            "grasped_maps": sorted(self.grasped_maps),
            "objects_fallen": sorted(self.objects_fallen),
            "decision_ms_median": _q(lat, 50),
            "decision_ms_p95": _q(lat, 95),
            "wall_s_per_interaction": _q(wall, 50),
            "wall_s": round(self.wall_s, 2),
        }


#: The stages of a push where the hand may brush a neighbour (``brush_candidates``).
_BRUSHABLE = ("the push line", "the retract")


def _like_refused(cand: PushCandidate, other: PushCandidate, detail: str, cfg) -> bool:
    """Whether the planner would refuse ``cand`` as it refused ``other`` (``detail``): the
    same part pushed within ``refused_angle_rad`` of the same direction; or, for a refusal
    at the pre-push pose, a hand start within ``refused_radius_m`` of that one."""
    if cand.angle_rad is None or other.angle_rad is None:
        return False
    turn = abs(math.remainder(cand.angle_rad - other.angle_rad, 2 * math.pi))
    same = cand.hypothesis == other.hypothesis and cand.part == other.part
    if same and turn < cfg.refused_angle_rad and cand.rotation_rad == other.rotation_rad:
        return True
    if detail.startswith("the pre-push pose") and cand.start_base is not None:
        if other.start_base is not None:
            return bool(np.linalg.norm(cand.start_base - other.start_base) < cfg.refused_radius_m)
    return False


class _Clock:
    """The stages of one decision, from its frame in to its plan accepted (ms)."""

    def __init__(self) -> None:
        self.start = self.last = time.perf_counter()
        self.stages: dict[str, float] = {}

    def mark(self, stage: str) -> None:
        now = time.perf_counter()
        self.stages[stage] = self.stages.get(stage, 0.0) + (now - self.last) * 1e3
        self.last = now

    def total_ms(self) -> float:
        return (self.last - self.start) * 1e3


def _q(values: list[float], q: float) -> float | None:
    return None if not values else round(float(np.percentile(values, q)), 2)


class Scorer:
    """Ground truth, read only to score: which object each hypothesis mostly shows (the
    instance mask under its segments) and whether a grasp lifted it."""

    def __init__(self, config: InteractionConfig):
        self.config = config
        self.names: dict[int, str] = {}

    def set_objects(self, objects) -> None:
        self.names = {o.index: o.name for o in objects}

    def object_of(self, frame: RGBDFrame, labels: np.ndarray | None, h: Hypothesis) -> str | None:
        gt = frame.ground_truth
        if gt is None or gt.instance_mask is None or labels is None or not h.segments:
            return None
        mask = gt.instance_mask[np.isin(labels, list(h.segments))]
        mask = mask[(mask >= 0) & (mask < ROBOT_MASK_VALUE)]  # objects only
        if not len(mask):
            return None
        values, counts = np.unique(mask, return_counts=True)
        return self.names.get(int(values[np.argmax(counts)]))

    def grasp_success(self, obj: str | None, outcome) -> bool | None:
        if obj is None or not outcome.completed:
            return None if obj is None else False
        return obj in outcome.held and outcome.rise_m.get(obj, 0.0) >= (
            self.config.grasp_success_lift_m
        )


class EpisodeRunner:
    """Runs one episode (module docstring). ``config``, when given, becomes the policy's
    configuration too: the policy decides by the rules the runner acts on."""

    def __init__(
        self,
        env: TabletopEnv,
        policy: Policy,
        *,
        pipeline_config: PipelineConfig | None = None,
        config: InteractionConfig | None = None,
        detector: GraspDetector | None = None,
        seed: int = 0,
        on_interaction: Callable[[Interaction], None] | None = None,
        on_frame: Callable[[RGBDFrame, Any], None] | None = None,
        observer: FrameObserver | None = None,
    ):
        self.env = env
        self.policy = policy
        # One configuration for the episode: the runner's, when given, is the policy's too
        # (its rules of singulation and its push preferences), else the policy's.
        if config is not None:
            policy.config = config
        self.config = policy.config
        self.pipeline = Pipeline(pipeline_config)
        self.detector = detector or AntipodalGrasps(self.config.grasp)
        self.gripper = fetch_gripper(env.robot)
        # The planner sees the hypotheses as octrees of their solid clouds: leaves as fine as
        # the clouds' spacing, so that an object does not grow by a coarse leaf.
        # Its IK gives up after a count of restarts, not a time: a seeded episode repeats
        # exactly whatever else the machine is doing.
        robot_config = env.arm.robot_config
        collision = dataclasses.replace(
            robot_config.collision, cloud_resolution_m=self.config.obstacle_spacing_m
        )
        ik = dataclasses.replace(robot_config.ik, max_restarts=self.config.ik_max_restarts)
        self.planner = PushPlanner(
            env.q_rest,
            env.robot,
            dataclasses.replace(robot_config, collision=collision, ik=ik),
        )
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.memory = Memory()
        self.scorer = Scorer(self.config)
        self.on_interaction = on_interaction
        self.on_frame = on_frame
        self.observer = observer
        self.interactions: list[Interaction] = []
        self.frames: list[RGBDFrame] = []
        self.grasps: list[GraspRecord] = []
        self._seen_max = 0

    # ------------------------------------------------------------------ the loop
    def run(self, scene_name: str = "") -> EpisodeResult:
        t_episode = time.perf_counter()
        env, cfg = self.env, self.config
        objects = env.truth_objects() if env.record_truth else []
        self.scorer.set_objects(objects)
        obs = env.reset()
        clock = _Clock()
        self._perceive(obs)
        clock.mark("perception")
        end = END_NO_INTERACTION
        try:
            while self.policy.interacts():
                if len(self.interactions) >= cfg.max_interactions:
                    end = END_LIMIT
                    break
                scene = estimate_scene(
                    self.pipeline,
                    obs.T_base_cam,
                    cfg,
                    self.memory.grasped,
                    self.planner.reach_centre_base,
                )
                self.memory.see(scene, cfg)
                clock.mark("scene")
                if scene.support is None:
                    end = END_NO_SUPPORT
                    break
                if not scene.hypotheses:  # cleared, or nothing on the table to begin with
                    end = END_CLEARED if self.memory.grasped else END_NO_HYPOTHESIS
                    break
                seen = sum(h.estimated_objects for h in scene.hypotheses)
                self._seen_max = max(self._seen_max, seen + len(self.memory.grasped))
                log.info(
                    "frame %d: %s",
                    scene.frame_index,
                    "; ".join(
                        f"{h.id} ({h.kind}, {len(h.points_base)} points, {h.keyframes} kf, "
                        f"segments {list(h.segments)})"
                        for h in scene.hypotheses
                    ),
                )
                decision = self.policy.decide(scene, self.memory, self.rng)
                clock.mark("policy")
                budget_left = self.memory.pushes < self._budget()
                acted = None
                if decision.grasp is not None:
                    acted = self._grasp(scene, decision.grasp, decision.grasp_reason, clock)
                if acted is None and budget_left:
                    acted = self._push(scene, decision.pushes, clock)
                if acted is None:
                    end = END_NOTHING if budget_left else END_BUDGET
                    break
                obs = acted
                clock = _Clock()
                self._perceive(obs)
                clock.mark("perception")
        finally:
            run = self.pipeline.finish(len(self.frames))
        if self.observer is not None:
            self.observer.on_finish(run)
        return EpisodeResult(
            scene=scene_name or env.scene.name,
            policy=self.policy.name,
            seed=self.seed,
            run=run,
            interactions=self.interactions,
            frames=self.frames,
            end_reason=end,
            grasps=self.grasps,
            objects=objects,
            renderer=env.renderer,
            wall_s=time.perf_counter() - t_episode,
            grasped_maps=sorted(self.memory.grasped & {m.id for m in run.maps}),
            objects_fallen=env.truth_fallen() if env.record_truth else [],
        )

    def _budget(self) -> int:
        cfg = self.config
        if cfg.max_pushes:
            return cfg.max_pushes
        return cfg.pushes_per_hypothesis * max(self._seen_max, 1)

    def _perceive(self, obs) -> None:
        self.frames.append(obs.frame)
        report = self.pipeline.process(obs.frame)
        if self.on_frame is not None:
            self.on_frame(obs.frame, report)
        if self.observer is not None:
            self.observer.on_frame(obs.frame, report, PipelineView(self.pipeline, report))

    def _log(self, inter: Interaction) -> None:
        self.interactions.append(inter)
        if self.on_interaction is not None:
            self.on_interaction(inter)

    # ------------------------------------------------------------------ pushes
    @staticmethod
    def _obstacles(
        scene: SceneEstimate, target: str, part: int | None, made: dict | None = None
    ) -> list[Obstacle]:
        """Every hypothesis' volume; of the target only its proposal ``part`` (the other
        proposals an obstacle of their own, ``"<id> rest"``): the planner leaves the target
        out where the hand touches it. ``made`` keeps the obstacles between calls (one
        decision's candidates share them; the planner then hashes each cloud once)."""
        made = {} if made is None else made
        out = []
        for h in scene.hypotheses:
            if h.id != target or part is None or len(h.parts) <= 1:
                if h.id not in made:
                    made[h.id] = Obstacle.cloud(h.id, h.solid_base)
                out.append(made[h.id])
                continue
            key = (h.id, part)
            if key not in made:
                rest = [p for k, p in enumerate(h.parts) if k != part]
                made[key] = (
                    Obstacle.cloud(h.id, h.parts[part]),
                    Obstacle.cloud(f"{h.id} rest", np.vstack(rest)),
                )
            out.extend(made[key])
        return out

    def _plan_push(
        self, scene: SceneEstimate, cand: PushCandidate, made: dict, q_now, brush: bool = False
    ):
        """The planner's push for one candidate; ``brush``: the hand may touch every other
        hypothesis on the line (``PushPlanner.plan``'s ``may_touch``)."""
        cfg = self.config
        obstacles = self._obstacles(scene, cand.hypothesis, cand.part, made)
        common = dict(
            target_name=cand.hypothesis,
            distance=cfg.push_distance_m if cand.distance_m is None else cand.distance_m,
            rotation=cand.rotation_rad,
            q_start=q_now,
            may_touch=tuple(o.name for o in obstacles if o.name != cand.hypothesis)
            if brush
            else (),
        )
        if cand.angle_rad is None:
            h = scene.by_id(cand.hypothesis)
            return self.planner.plan_potential(
                cand.contact_base,
                scene.other_centroids(h),
                scene.support,
                self.rng,
                obstacles,
                **common,
            )
        return self.planner.plan(
            cand.angle_rad,
            scene.support,
            obstacles,
            target=cand.contact_base,
            potential_angle=cand.potential_angle_rad,
            **common,
        )

    def _push(self, scene: SceneEstimate, candidates: list[PushCandidate], clock: _Clock):
        cfg = self.config
        q_now = self.env.measured_q()
        refusals: dict[str, int] = {}
        tried = 0
        last = None
        refused: list[tuple[PushCandidate, str]] = []  # this decision's refusals
        made: dict = {}  # the decision's obstacles (_obstacles)
        collided: list[PushCandidate] = []  # refused for a collision on the line, in order
        for cand in candidates:
            if tried >= cfg.push_candidates:
                break
            if any(_like_refused(cand, r, detail, cfg) for r, detail in refused):
                continue  # the planner refused one like it a moment ago: skip, not plan
            tried += 1
            plan = self._plan_push(scene, cand, made, q_now)
            last = (cand, plan)
            if plan.ok:
                break
            refusals[plan.reason] = refusals.get(plan.reason, 0) + 1
            refused.append((cand, plan.detail))
            if plan.reason == COLLISION and plan.detail.startswith(_BRUSHABLE):
                collided.append(cand)
            if plan.reason == UNREACHABLE and cand.start_base is not None:
                self.memory.unreachable.append((cand.start_base, float(plan.angle_rad)))
            log.debug(
                "push %s at %.0f deg refused: %s",
                cand.reason,
                math.degrees(plan.angle_rad),
                plan.detail,
            )
        if last is not None and not last[1].ok and cfg.brush_candidates:
            # In touching clutter every line brushes a neighbour: the best candidates refused
            # for a collision are planned again with the hand allowed to touch the others on
            # the line (the pre-push pose and the descent still keep clear of them).
            for cand in collided[: cfg.brush_candidates]:
                tried += 1
                plan = self._plan_push(scene, cand, made, q_now, brush=True)
                if plan.ok:
                    brushing = cand.reason + ", brushing its neighbours"
                    cand = dataclasses.replace(cand, reason=brushing)
                    last = (cand, plan)
                    break
                refusals[plan.reason] = refusals.get(plan.reason, 0) + 1
        if last is None:
            return None
        cand, plan = last
        h = scene.by_id(cand.hypothesis)
        clock.mark("push planning")
        decision_ms = clock.total_ms()
        inter = Interaction(
            kind="push",
            map=h.map_id,
            hypothesis=h.id,
            frame=scene.frame_index,
            decision_ms=decision_ms,
            outcome="done" if plan.ok else "refused",
            reason=cand.reason if plan.ok else f"{plan.reason}: {plan.detail}",
            candidates_tried=tried,
            refusals=refusals,
            details={
                "angle_deg": round(math.degrees(plan.angle_rad), 2),
                "potential_angle_deg": None
                if plan.potential_angle_rad is None
                else round(math.degrees(plan.potential_angle_rad), 2),
                "distance_m": round(plan.distance_m, 4),
                "rotation_rad": round(cand.rotation_rad, 3),
                "contact_base": [round(float(v), 4) for v in cand.contact_base],
                "planning_ms": round(plan.planning_time_s * 1e3, 2),
            },
            object=self._object_of(h),
            timing_ms=dict(clock.stages),
        )
        if not plan.ok:
            self._log(inter)
            return None
        t_act = time.perf_counter()
        result, obs_next = self.env.push(plan)
        inter.duration_s = result.duration_s
        inter.wall_s = decision_ms / 1e3 + (time.perf_counter() - t_act)
        if not result.completed:  # the world refused it after all (should not happen)
            inter.outcome, inter.reason = "refused", result.reason
        if result.completed:
            self.memory.pushes += 1
            # The policy's hand start, or the plan's (the paper's pushes have no estimate).
            start = cand.start_base if cand.start_base is not None else plan.line_start
            self.memory.pushed(h, start, plan.angle_rad)
            if h.kind == MAP and cfg.push_motion_gate:
                self._expect_push(scene, h, plan.angle_rad, plan.distance_m)
            if h.kind == MAP and h.id in self.memory.maps:
                self.memory.maps[h.id].pushes += 1
                self.memory.maps[h.id].pushes_since_keyframe += 1
                self.memory.maps[h.id].last_pushed_frame = scene.frame_index
                self.memory.maps[h.id].grasp_due = True
        self._log(inter)
        return obs_next

    def _expect_push(self, scene: SceneEstimate, h: Hypothesis, angle: float, distance: float):
        """Tell the pipeline that map ``h`` was pushed ``distance`` along ``angle`` (in the
        support's plane, from its x side towards y): its next registration keeps to the
        push's gate (``push_gate_*``; :class:`~gtsam_ip.registration.types.MotionGate`)."""
        cfg = self.config
        track = self.pipeline.maps[h.map_id]
        points_map, _ = track.map.model_points()
        if track.T_map_cam_last is None or not len(points_map) or scene.support is None:
            return
        direction_base = scene.support.direction(angle)
        direction_cam = scene.T_base_cam[:3, :3].T @ direction_base
        self.pipeline.expect_motion(
            h.map_id,
            MotionGate(
                np.array(track.T_map_cam_last),
                points_map.mean(axis=0),
                direction_cam,
                float(distance),
                cfg.push_gate_margin_m,
                cfg.push_gate_side_m,
                cfg.push_gate_turn_rad,
            ),
        )

    # ------------------------------------------------------------------ grasps
    def propose_grasps(self, scene: SceneEstimate, h: Hypothesis) -> list[GraspCandidate]:
        """Ranked grasp candidates on ``h``'s model (completed as configured), clear of the
        other hypotheses' clouds."""
        points = h.points_base
        if self.config.grasp_completion == "mirror":
            camera = scene.T_base_cam[:3, 3]
            points, _ = mirror_completion(points, scene.support, camera)
        others = [o.points_base for o in scene.hypotheses if o.id != h.id]
        obstacle_points = np.vstack(others) if others else None
        # The arm's workspace: the hand comes from the arm's side (its approach away from
        # the arm's first joint, within grasp_max_approach_rad of that line), never towards
        # it. The detector tests it before it cuts its ranking to its most candidates.
        centre = self.planner.reach_centre_base
        limit = math.cos(self.config.grasp_max_approach_rad)

        def from_the_arms_side(c: GraspCandidate) -> bool:
            u = c.T_base_hand[:3, 3] - centre
            return bool(c.approach @ (u / np.linalg.norm(u)) >= limit)

        out = self.detector.propose(
            points,
            scene.support,
            self.gripper,
            obstacle_points,
            seed=self.seed,
            accept=from_the_arms_side,
        )
        log.debug(
            "grasp proposals on %s: %d points, %d candidates from the arm's side; "
            "hand poses dropped by reason: %s",
            h.id,
            len(points),
            len(out),
            getattr(self.detector, "last_stats", {}),
        )
        return out

    def _grasp(self, scene: SceneEstimate, map_id: str, reason: str, clock: _Clock):
        cfg = self.config
        h = scene.by_id(map_id)
        proposed = self.propose_grasps(scene, h)
        candidates = [c for c in proposed if c.score >= cfg.grasp_min_score]
        clock.mark("grasp proposals")
        # Every hypothesis' volume, the target's too: the arm's way to the pre-grasp pose must
        # not knock the target away; only the hand on its way in may touch it (target_name).
        obstacles = self._obstacles(scene, h.id, None)
        q_now = self.env.measured_q()
        refusals: dict[str, int] = {}
        plan, rank = None, None
        for k, cand in enumerate(candidates[: cfg.grasp_candidates_planned]):
            p = self.planner.plan_grasp(
                cand.T_base_hand,
                scene.support,
                obstacles,
                target_name=h.id,
                approach_m=cfg.grasp_approach_m,
                lift_m=cfg.grasp_lift_m,
                opening_m=self.gripper.max_opening / 2,
                q_start=q_now,
            )
            if p.ok:
                plan, rank = p, k
                break
            refusals[p.reason] = refusals.get(p.reason, 0) + 1
            log.debug("grasp candidate %d %s refused: %s", k, cand.summary(), p.detail)
        clock.mark("grasp planning")
        decision_ms = clock.total_ms()
        tried = min(len(candidates), cfg.grasp_candidates_planned) if plan is None else rank + 1
        inter = Interaction(
            kind="grasp",
            map=h.map_id,
            hypothesis=h.id,
            frame=scene.frame_index,
            decision_ms=decision_ms,
            outcome="refused",
            reason=reason,
            candidates_tried=tried,
            refusals=refusals,
            keyframes=h.keyframes,
            details={"candidates": len(candidates)},
            object=self._object_of(h),
            timing_ms=dict(clock.stages),
        )
        # The picture's candidates: the top ones, and down to the executed one.
        shown = max(cfg.grasp_picture_candidates, 0 if rank is None else rank + 1)
        record = GraspRecord(
            scene.frame_index, h.id, h.points_base, candidates[:shown], rank, scene.T_base_cam, None
        )
        self.grasps.append(record)
        mem = self.memory.maps.setdefault(h.id, MapMemory(scene.frame_index, h.keyframes))
        mem.grasp_due = False  # the paper's experiment: one grasp after each push
        if plan is None:
            inter.reason = (
                "no grasp candidate on the model"
                if not proposed
                else f"no grasp candidate scoring at least {cfg.grasp_min_score:g}"
                if not candidates
                else f"no reachable candidate of {len(candidates)}"
            )
            mem.grasp_failed(h.keyframes)
            self._log(inter)
            return None
        cand = candidates[rank]
        inter.rank, inter.score = rank, cand.score
        inter.details["grasp"] = cand.summary()
        self.pipeline.keep_segments(f"{KEPT_VIEW_PREFIX}grasp {h.id} {scene.frame_index}")
        t_act = time.perf_counter()
        outcome, obs_next = self.env.grasp(
            plan, cfg.grasp_hold_s, put_back=cfg.grasp_after_every_push
        )
        inter.duration_s = outcome.duration_s
        inter.wall_s = decision_ms / 1e3 + (time.perf_counter() - t_act)
        inter.outcome = "done" if outcome.holding else "failed"
        inter.details["finger_gap_m"] = round(outcome.finger_gap_m, 4)
        inter.success = self.scorer.grasp_success(inter.object, outcome)
        record.success = inter.success
        if outcome.holding and not cfg.grasp_after_every_push:
            self.memory.grasped.add(h.id)
            if h.kind == MAP:
                self.pipeline.retire(h.id, "grasped")
        elif not outcome.holding:
            mem.grasp_failed(h.keyframes)
        self._log(inter)
        return obs_next

    def _object_of(self, h: Hypothesis) -> str | None:
        snap = self.pipeline.last_segments
        frame = self.frames[-1] if self.frames else None
        if frame is None or snap is None:
            return None
        return self.scorer.object_of(frame, snap.labels, h)


__all__ = ["EpisodeResult", "EpisodeRunner", "GraspRecord", "Interaction", "Scorer"]
