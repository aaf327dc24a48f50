"""A small transform tree over time, enough to read ground truth from a bag's /tf.

Each edge is ``T_parent_child`` sampled at stamps (``/tf``) or fixed (``/tf_static``, or a
``/tf`` edge whose samples never change, as static transforms republished by ROS1's
static_transform_publisher are). :meth:`TransformTree.lookup` chains the edges between two
frames through their common ancestor, each edge interpolated at the query stamp as TUM
trajectories are (:func:`gtsam_ip.io.tum_trajectory.interpolate_poses`). Frame names are
compared without a leading slash (``/world`` is ``world``), as tf2 does.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from gtsam_ip.geometry import inv_T
from gtsam_ip.io.tum_trajectory import interpolate_poses

log = logging.getLogger(__name__)

#: Samples of one edge closer than this (in every matrix entry) are the same transform.
_STATIC_TOLERANCE = 1e-9


def frame_name(name: str) -> str:
    return str(name).lstrip("/")


@dataclass
class _Edge:
    parent: str
    stamps: list[int] = field(default_factory=list)
    poses: list[np.ndarray] = field(default_factory=list)
    static: bool = False
    #: Filled by :meth:`TransformTree._freeze`.
    sorted_stamps: np.ndarray | None = None
    sorted_poses: np.ndarray | None = None


class TransformTree:
    """Transforms ``T_parent_child`` over time; :meth:`lookup` gives ``T_target_source``."""

    def __init__(self) -> None:
        self._edges: dict[str, _Edge] = {}
        self._frozen = False

    def add(
        self, parent: str, child: str, stamp_ns: int, T_parent_child: np.ndarray, static: bool
    ) -> None:  # noqa: N803
        parent, child = frame_name(parent), frame_name(child)
        edge = self._edges.get(child)
        if edge is None:
            edge = self._edges[child] = _Edge(parent)
        elif edge.parent != parent:
            log.warning(
                "tf: %s has parents %s and %s; keeping %s", child, edge.parent, parent, edge.parent
            )
            return
        edge.static |= static
        edge.stamps.append(int(stamp_ns))
        edge.poses.append(np.asarray(T_parent_child, dtype=float))
        self._frozen = False

    def frames(self) -> set[str]:
        return set(self._edges) | {e.parent for e in self._edges.values()}

    def _freeze(self) -> None:
        for edge in self._edges.values():
            order = np.argsort(edge.stamps, kind="stable")
            stamps = np.asarray(edge.stamps, dtype=np.int64)[order]
            poses = np.asarray(edge.poses)[order]
            keep = np.concatenate([[True], np.diff(stamps) > 0])  # one sample per stamp
            edge.sorted_stamps, edge.sorted_poses = stamps[keep], poses[keep]
            if np.all(np.abs(poses - poses[0]) <= _STATIC_TOLERANCE):
                edge.static = True
        self._frozen = True

    def _to_root(self, frame: str) -> list[str]:
        path = [frame]
        while path[-1] in self._edges:
            path.append(self._edges[path[-1]].parent)
            if len(path) > len(self._edges) + 1:  # a cycle: malformed tf
                break
        return path

    def _edge_at(self, child: str, stamp_ns: int, tolerance_ns: int) -> np.ndarray | None:
        edge = self._edges[child]
        if edge.static:
            return edge.sorted_poses[-1]
        return interpolate_poses(edge.sorted_stamps, edge.sorted_poses, [stamp_ns], tolerance_ns)[0]

    def _T_ancestor(self, path: list[str], stamp_ns: int, tolerance_ns: int) -> np.ndarray | None:  # noqa: N802
        """T_{path[-1]}_{path[0]} along a child-to-ancestor path."""
        T = np.eye(4)  # noqa: N806
        for child in reversed(path[:-1]):
            step = self._edge_at(child, stamp_ns, tolerance_ns)
            if step is None:
                return None
            T = T @ step  # noqa: N806
        return T

    def lookup(
        self, target: str, source: str, stamp_ns: int, tolerance_ns: int
    ) -> np.ndarray | None:
        """``T_target_source`` at ``stamp_ns`` (maps points of ``source`` into ``target``),
        or None when the frames are not connected or an edge has no sample within
        ``tolerance_ns``."""
        if not self._frozen:
            self._freeze()
        target, source = frame_name(target), frame_name(source)
        up_source, up_target = self._to_root(source), self._to_root(target)
        common = next((f for f in up_source if f in set(up_target)), None)
        if common is None:
            return None
        path_s = up_source[: up_source.index(common) + 1]
        path_t = up_target[: up_target.index(common) + 1]
        T_common_source = self._T_ancestor(path_s, stamp_ns, tolerance_ns)  # noqa: N806
        T_common_target = self._T_ancestor(path_t, stamp_ns, tolerance_ns)  # noqa: N806
        if T_common_source is None or T_common_target is None:
            return None
        return inv_T(T_common_target) @ T_common_source
