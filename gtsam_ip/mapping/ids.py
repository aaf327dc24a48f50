"""Landmark ids: one allocator shared by every map of a run makes them unique across maps.

A splitter moves landmarks from a parent map to a child with their ids unchanged, and events
name landmarks by id, so an id must never mean two landmarks in one run. Keyframe numbers
stay per map (``X(k)`` lives in one graph; a child keeps its parent's numbers for the
keyframe poses it copies).
"""

from __future__ import annotations


class LandmarkIds:
    """Hands out point and plane landmark ids in increasing order, never twice."""

    def __init__(self, next_point: int = 0, next_plane: int = 0):
        self.next_point = int(next_point)
        self.next_plane = int(next_plane)

    def point(self) -> int:
        j = self.next_point
        self.next_point += 1
        return j

    def plane(self) -> int:
        j = self.next_plane
        self.next_plane += 1
        return j

    def reserve(self, next_point: int, next_plane: int) -> None:
        """Never hand out ids below these (e.g. those of a loaded map)."""
        self.next_point = max(self.next_point, int(next_point))
        self.next_plane = max(self.next_plane, int(next_plane))

    def __repr__(self) -> str:
        return f"LandmarkIds(next_point={self.next_point}, next_plane={self.next_plane})"
