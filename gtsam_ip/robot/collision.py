"""Collision checks with Pinocchio's geometry model (coal): the robot against itself, against
boxes (the table) and against point clouds (the models of the maps).

The robot's collision geometry is the URDF's ``<collision>`` shapes. Self-collision checks every
pair of links except the pairs that can never touch (for the Fetch,
``robot/fetch/collision_pairs.yaml``: adjacent links, whose shapes overlap at the joints by
design, and pairs the kinematics keep apart). Obstacles are given in the robot's base frame:
a box by its pose and size, a point cloud as an (N, 3) array turned into a coal octree whose
occupied leaves (``CollisionConfig.cloud_resolution_m`` wide) stand for the surface.
:meth:`CollisionChecker.check` returns every pair in contact, not only the first.
"""

from __future__ import annotations

import itertools
from collections.abc import Collection, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import coal
import numpy as np
import pinocchio as pin

from gtsam_ip.config import load_strict_yaml
from gtsam_ip.errors import ConfigError, InputError
from gtsam_ip.robot.config import DEFAULT_COLLISION_CONFIG, CollisionConfig
from gtsam_ip.robot.model import FETCH_COLLISION_PAIRS, RobotModel

LinkPair = tuple[str, str]

#: The never-touch pairs of a URDF live beside it under this name.
PAIRS_FILE_NAME = FETCH_COLLISION_PAIRS.name


def _pair(a: str, b: str) -> LinkPair:
    return (a, b) if a <= b else (b, a)


def load_link_pairs(path: str | Path, robot: RobotModel | None = None) -> frozenset[LinkPair]:
    """The never-touch pairs of a pairs file: a YAML mapping of groups (the Fetch's file has
    ``adjacent``, ``apart`` and ``by_design``) to lists of ``[link, link]``. With ``robot``,
    every name must be one of its links."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise InputError(path, "no such collision-pairs file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(path, f"cannot read ({exc})") from None
    data = load_strict_yaml(text, lambda problem: InputError(path, problem))
    if not isinstance(data, dict):
        raise InputError(path, "expected a mapping of groups to lists of link pairs")
    pairs = set()
    for group, items in data.items():
        if not isinstance(items, list):
            raise InputError(path, f"{group}: expected a list of [link, link] pairs")
        for i, item in enumerate(items):
            if not (
                isinstance(item, list) and len(item) == 2 and all(isinstance(s, str) for s in item)
            ):
                raise InputError(path, f"{group}[{i}]: expected [link, link], got {item!r}")
            if robot is not None:
                for name in item:
                    if name not in robot.link_names:
                        raise InputError(path, f"{group}[{i}]: {name!r} is not a link of the robot")
            pairs.add(_pair(*item))
    return frozenset(pairs)


def default_allowed_pairs(robot: RobotModel) -> frozenset[LinkPair]:
    """The pairs file beside the robot's URDF (``collision_pairs.yaml``, as for the Fetch) or,
    without one, the adjacent links."""
    path = robot.urdf_path.with_name(PAIRS_FILE_NAME)
    return load_link_pairs(path, robot) if path.is_file() else adjacent_link_pairs(robot)


def adjacent_link_pairs(robot: RobotModel) -> frozenset[LinkPair]:
    """Pairs of links joined by one joint (links without geometry in between are skipped over:
    the fixed frames of a sensor do not separate its parent from its children)."""
    model = robot.model
    geometric = set(_link_geometries(robot))
    parent_link: dict[str, str] = {}
    for frame in model.frames:
        if frame.type == pin.FrameType.BODY and frame.name != robot.root_frame:
            # A body's parent frame is the joint frame that carries it; that one's parent is
            # the previous body.
            joint_frame = model.frames[frame.parentFrame]
            parent_link[frame.name] = model.frames[joint_frame.parentFrame].name
    pairs = set()
    for link in geometric:
        parent = parent_link.get(link)
        while parent is not None and parent not in geometric:
            parent = parent_link.get(parent)
        if parent is not None:
            pairs.add(_pair(link, parent))
    return frozenset(pairs)


def _link_geometries(robot: RobotModel) -> dict[str, list[int]]:
    geom = pin.buildGeomFromUrdfString(robot.model, robot.urdf_xml, pin.GeometryType.COLLISION)
    out: dict[str, list[int]] = {}
    for gid, obj in enumerate(geom.geometryObjects):
        out.setdefault(robot.model.frames[obj.parentFrame].name, []).append(gid)
    return out


@dataclass(frozen=True)
class CollisionReport:
    """The pairs in contact at one configuration: ``self_pairs`` (link, link) sorted by name,
    ``obstacle_pairs`` (link, obstacle)."""

    self_pairs: tuple[LinkPair, ...]
    obstacle_pairs: tuple[LinkPair, ...]

    @property
    def in_collision(self) -> bool:
        return bool(self.self_pairs or self.obstacle_pairs)

    def __bool__(self) -> bool:
        return self.in_collision

    def links(self) -> set[str]:
        """The robot links in any contact."""
        return {a for p in self.self_pairs for a in p} | {link for link, _ in self.obstacle_pairs}

    def obstacles(self) -> set[str]:
        return {name for _, name in self.obstacle_pairs}


class CollisionChecker:
    """Self-collision and obstacle checks for one robot, at full robot configurations (one
    value per joint of the robot; ``Chain.to_robot`` turns an IK answer into one).

    ``allowed_pairs`` are link pairs never checked (default: :func:`default_allowed_pairs`).
    Obstacles are named; adding one with an existing name replaces it.
    """

    def __init__(
        self,
        robot: RobotModel,
        config: CollisionConfig = DEFAULT_COLLISION_CONFIG,
        allowed_pairs: Iterable[LinkPair] | None = None,
    ):
        self.robot = robot
        self.config = config
        if allowed_pairs is None:
            allowed_pairs = default_allowed_pairs(robot)
        self.allowed_pairs = frozenset(_pair(*p) for p in allowed_pairs)
        self._geom = pin.buildGeomFromUrdfString(
            robot.model, robot.urdf_xml, pin.GeometryType.COLLISION
        )
        self._robot_geoms = self._geom.ngeoms
        self._geom_link = [
            robot.model.frames[o.parentFrame].name for o in self._geom.geometryObjects
        ]
        for i, j in itertools.combinations(range(self._robot_geoms), 2):
            a, b = self._geom_link[i], self._geom_link[j]
            if a != b and _pair(a, b) not in self.allowed_pairs:
                self._geom.addCollisionPair(pin.CollisionPair(i, j))
        self._self_pairs = len(self._geom.collisionPairs)
        self._pair_names: list[LinkPair] = []
        self._describe_pairs()
        self._obstacles: dict[str, pin.GeometryObject] = {}
        self._data = robot.model.createData()
        self._geom_data: pin.GeometryData | None = None
        self._active: list[bool] = []

    @property
    def checked_self_pairs(self) -> list[LinkPair]:
        """The link pairs the self-collision check tests."""
        return sorted(set(self._pair_names[: self._self_pairs]))

    @property
    def obstacle_names(self) -> tuple[str, ...]:
        return tuple(self._obstacles)

    # ------------------------------------------------------------------ obstacles

    def add_box(self, name: str, T_base_box: np.ndarray, size: Iterable[float]) -> None:  # noqa: N803
        """A box of ``size`` (x, y, z extents, m) centred at ``T_base_box`` (e.g. the table)."""
        self._set_obstacle(name, *self.box_shape(name, T_base_box, size))

    @staticmethod
    def box_shape(name: str, T_base_box: np.ndarray, size: Iterable[float]):  # noqa: N803
        """The shape and placement :meth:`add_box` makes (for :meth:`set_obstacles`)."""
        size = np.asarray(size, dtype=np.float64)
        if size.shape != (3,) or not np.all(size > 0):
            raise ConfigError(f"obstacle {name!r}: box size must be 3 positive lengths, got {size}")
        T = np.asarray(T_base_box, dtype=np.float64)
        if T.shape != (4, 4):
            raise ConfigError(f"obstacle {name!r}: T_base_box must be 4x4, got {T.shape}")
        return coal.Box(*size), pin.SE3(T[:3, :3], T[:3, 3])

    def cloud_shape(self, name: str, points_base: np.ndarray, resolution_m: float | None = None):
        """The octree :meth:`add_point_cloud` makes of ``points_base`` (for
        :meth:`set_obstacles`; a caller may keep it for the next scene with that cloud)."""
        points = np.asarray(points_base, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
            raise ConfigError(f"obstacle {name!r}: points must be a non-empty (N, 3) array")
        if not np.all(np.isfinite(points)):
            raise ConfigError(f"obstacle {name!r}: points must be finite")
        resolution = self.config.cloud_resolution_m if resolution_m is None else resolution_m
        if not resolution > 0:
            raise ConfigError(f"obstacle {name!r}: resolution must be positive, got {resolution}")
        return coal.makeOctree(np.ascontiguousarray(points), float(resolution))

    def set_obstacles(self, obstacles: Iterable[tuple[str, Any, pin.SE3]]) -> None:
        """Replace every obstacle by ``(name, coal shape, placement)`` triples at once: one
        rebuild of the pairs instead of one per :meth:`add_box` or :meth:`add_point_cloud`."""
        self._obstacles = {
            name: pin.GeometryObject(name, 0, 0, placement, shape)
            for name, shape, placement in obstacles
        }
        self._rebuild_obstacles()

    def add_point_cloud(
        self, name: str, points_base: np.ndarray, resolution_m: float | None = None
    ) -> None:
        """A point cloud ((N, 3), base frame) as an octree of ``resolution_m`` leaves (default
        ``config.cloud_resolution_m``)."""
        tree = self.cloud_shape(name, points_base, resolution_m)
        self._set_obstacle(name, tree, pin.SE3.Identity())

    def remove(self, name: str) -> None:
        if name not in self._obstacles:
            raise ConfigError(f"no obstacle named {name!r} (obstacles: {list(self._obstacles)})")
        del self._obstacles[name]
        self._rebuild_obstacles()

    def clear(self) -> None:
        self._obstacles.clear()
        self._rebuild_obstacles()

    def _set_obstacle(self, name: str, shape, placement: pin.SE3) -> None:
        self._obstacles[name] = pin.GeometryObject(name, 0, 0, placement, shape)
        self._rebuild_obstacles()

    def _rebuild_obstacles(self) -> None:
        # Pinocchio cannot drop a geometry object's pairs one by one cheaply: rebuild the
        # obstacle part of the model (the robot's objects and self pairs stay first).
        for obj_name in [o.name for o in self._geom.geometryObjects][self._robot_geoms :]:
            self._geom.removeGeometryObject(obj_name)
        for obj in self._obstacles.values():
            gid = self._geom.addGeometryObject(obj)
            for i in range(self._robot_geoms):
                self._geom.addCollisionPair(pin.CollisionPair(i, gid))
        self._describe_pairs()
        self._geom_data = None

    def _describe_pairs(self) -> None:
        """(link, link) of each self pair, then (link, obstacle) of each obstacle pair."""
        names = [o.name for o in self._geom.geometryObjects]
        self._pair_names = []
        for k, cp in enumerate(self._geom.collisionPairs):
            a = self._geom_link[cp.first]
            if k < self._self_pairs:
                self._pair_names.append(_pair(a, self._geom_link[cp.second]))
            else:
                self._pair_names.append((a, names[cp.second]))

    # ------------------------------------------------------------------ checks

    def _geometry_data(self) -> pin.GeometryData:
        if self._geom_data is None:
            gd = pin.GeometryData(self._geom)
            for k in range(len(self._geom.collisionPairs)):
                margin = (
                    self.config.self_margin_m
                    if k < self._self_pairs
                    else self.config.obstacle_margin_m
                )
                gd.collisionRequests[k].security_margin = margin
            self._geom_data = gd
            self._active = [True] * len(self._geom.collisionPairs)
        return self._geom_data

    def check(
        self,
        q: np.ndarray,
        self_collision: bool = True,
        obstacles: bool = True,
        ignore: Collection[str | LinkPair] = (),
    ) -> CollisionReport:
        """Every pair in contact (closer than the configured margins) at configuration ``q``;
        ``ignore`` leaves out obstacles by name (against every link) and (link, obstacle)
        pairs (e.g. the hand against what it pushes, the rest of the arm still checked)."""
        q = self.robot.check(q)
        gd = self._geometry_data()
        n_self, n_pairs = self._self_pairs, len(self._pair_names)
        active = [self_collision] * n_self
        if ignore:
            names = self._pair_names
            active += [
                obstacles and names[k][1] not in ignore and names[k] not in ignore
                for k in range(n_self, n_pairs)
            ]
        else:
            active += [obstacles] * (n_pairs - n_self)
        if active != self._active:
            for k, on in enumerate(active):
                if on:
                    gd.activateCollisionPair(k)
                else:
                    gd.deactivateCollisionPair(k)
            self._active = active
        self_hits, obstacle_hits = set(), set()
        if pin.computeCollisions(self.robot.model, self._data, self._geom, gd, q, False):
            results = gd.collisionResults
            for k, names in enumerate(self._pair_names):
                if active[k] and results[k].isCollision():
                    (self_hits if k < n_self else obstacle_hits).add(names)
        return CollisionReport(tuple(sorted(self_hits)), tuple(sorted(obstacle_hits)))

    def self_collisions(self, q: np.ndarray) -> tuple[LinkPair, ...]:
        return self.check(q, obstacles=False).self_pairs

    def obstacle_collisions(self, q: np.ndarray) -> tuple[LinkPair, ...]:
        return self.check(q, self_collision=False).obstacle_pairs


def never_touching_pairs(
    robot: RobotModel,
    samples: int = 20000,
    margin_m: float = 0.01,
    seed: int = 0,
    refine_steps: int = 400,
) -> tuple[frozenset[LinkPair], frozenset[LinkPair], dict[LinkPair, float]]:
    """``(adjacent, apart, closest)``: the adjacent link pairs; the other pairs that stay more
    than ``margin_m`` apart in every configuration; and each non-adjacent pair's smallest
    distance found (negative: penetration).

    The smallest distance of a pair is searched, not only sampled: ``samples`` configurations
    (half uniform within the limits, half with each joint at a limit with probability 1/3, as
    the closest approaches sit at the limits), then a local search from the pair's three
    closest samples (random steps over the joints, shrinking, ``refine_steps`` each). Uniform
    sampling alone missed contacts at the limits here. Used to write the pairs file.
    """
    adjacent = adjacent_link_pairs(robot)
    geom = pin.buildGeomFromUrdfString(robot.model, robot.urdf_xml, pin.GeometryType.COLLISION)
    links = [robot.model.frames[o.parentFrame].name for o in geom.geometryObjects]
    candidates: dict[LinkPair, list[int]] = {}
    for i, j in itertools.combinations(range(geom.ngeoms), 2):
        pair = _pair(links[i], links[j])
        if links[i] != links[j] and pair not in adjacent:
            candidates.setdefault(pair, []).append(len(geom.collisionPairs))
            geom.addCollisionPair(pin.CollisionPair(i, j))
    model, data, gd = robot.model, robot.model.createData(), pin.GeometryData(geom)
    rng = np.random.default_rng(seed)
    lower, upper = robot.lower, robot.upper

    def sample() -> np.ndarray:
        q = rng.uniform(lower, upper)
        if rng.random() < 0.5:
            at = rng.integers(0, 3, robot.n)
            q = np.where(at == 1, lower, np.where(at == 2, upper, q))
        return q

    n_pairs = len(geom.collisionPairs)
    best = np.full((3, n_pairs), np.inf)  # the three smallest distances per pair ...
    best_q = np.zeros((3, n_pairs, robot.n))  # ... and their configurations
    for _ in range(samples):
        q = sample()
        pin.computeDistances(model, data, geom, gd, q)
        d = np.array([r.min_distance for r in gd.distanceResults])
        for rank in range(3):
            better = d < best[rank]
            if not better.any():
                break
            # push the worse ranks down before writing this one
            for lower_rank in range(2, rank, -1):
                best[lower_rank, better] = best[lower_rank - 1, better]
                best_q[lower_rank, better] = best_q[lower_rank - 1, better]
            best[rank, better] = d[better]
            best_q[rank, better] = q
            d = np.where(better, np.inf, d)

    def distance(k: int, q: np.ndarray) -> float:
        pin.updateGeometryPlacements(model, data, geom, gd, q)
        return pin.computeDistance(geom, gd, k).min_distance

    closest: dict[LinkPair, float] = {}
    span = upper - lower
    for pair, ks in candidates.items():
        found = float(np.min(best[:, ks]))
        for k in ks:
            for rank in range(3):
                q = best_q[rank, k].copy()
                d = best[rank, k]
                step = 0.2
                for _ in range(refine_steps):
                    trial = np.clip(q + rng.normal(0.0, step, robot.n) * span, lower, upper)
                    dt = distance(k, trial)
                    if dt < d:
                        q, d = trial, dt
                    else:
                        step = max(step * 0.98, 1e-3)
                found = min(found, d)
        closest[pair] = found
    apart = frozenset(p for p, d in closest.items() if d > margin_m)
    return adjacent, apart, closest
