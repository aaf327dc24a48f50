"""Triangle meshes of the simulated objects, with texture coordinates, and OBJ files.

Primitives (box, cylinder, sphere) are tessellated with a texture atlas: every face (box
faces, the cylinder's side and caps, the sphere's latitude-longitude sheet) gets its own
region of one texture, sized at ``px_per_m`` texture pixels per metre of surface so that
textures keep their physical scale and no two faces share texels. pybullet's own GEOM_BOX
texturing maps a mirrored quarter of the image per face (api_notes), hence these meshes.

The room around the table (floor, walls, ceiling, furniture) is a list of :class:`StaticPart`:
textured rectangles facing into the room over collision boxes behind them. Walls of the same
texture share one image, a strip running round the room, so that it continues round the
corners and no wall repeats another.

Mesh files (Wavefront OBJ, optionally from pybullet_data) are scaled and re-centred on the
centre of their bounding box. Every mesh here is in its object frame, which is also the
pybullet base frame of the body (its inertial frame sits at the origin), so
``T_world_obj @ vertex`` is where the rendered surface is. UVs follow OBJ: v = 1 is the
image's top row (verified against both pybullet renderers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gtsam_ip.errors import SceneError

if TYPE_CHECKING:
    from gtsam_ip.sim.scene import ObjectSpec, RoomSpec, TextureSpec

#: Tessellation of curved primitives: the cylinder's facets deviate r * 1.2e-3 from the
#: true surface, the sphere's r * 4.8e-3 (0.2 mm at 4 cm).
CYLINDER_SEGMENTS = 64
SPHERE_SEGMENTS = 64
SPHERE_RINGS = 32
#: Texels between atlas regions, so that filtering never bleeds one face into another.
ATLAS_PADDING_PX = 4
#: Largest atlas side; larger surfaces get a lower texel density.
MAX_ATLAS_PX = 4096
#: Texture sides are multiples of this: pybullet's EGL renderer uploads RGB rows with 4-byte
#: alignment, so other widths come out sheared and discoloured.
TEXTURE_SIDE_MULTIPLE = 4


def texture_side(n: float) -> int:
    """A texture side of at least ``n`` pixels that the EGL renderer uploads correctly."""
    m = TEXTURE_SIDE_MULTIPLE
    return max(m, int(math.ceil(n / m)) * m)


@dataclass
class TexturedMesh:
    """A triangle mesh with per-corner attributes (vertices are split at UV seams).

    ``uvs`` index a texture of ``atlas_size`` (width, height) pixels when the mesh laid out
    its own atlas; ``texture_file`` is the texture a mesh file's material names.
    """

    vertices: np.ndarray  # (N, 3) float64, metres, object frame
    triangles: np.ndarray  # (M, 3) int64, counter-clockwise seen from outside
    uvs: np.ndarray | None = None  # (N, 2)
    normals: np.ndarray | None = None  # (N, 3) unit
    atlas_size: tuple[int, int] | None = None
    texture_file: Path | None = None
    parts: list[np.ndarray] = field(default_factory=list)  # vertex indices per OBJ object

    def welded(self, decimals: int = 7) -> tuple[np.ndarray, np.ndarray]:
        """Vertices merged where they coincide, and the triangles over them (ground truth)."""
        key = np.round(self.vertices, decimals)
        unique, inverse = np.unique(key, axis=0, return_inverse=True)
        tris = inverse.reshape(-1)[self.triangles]
        keep = (tris[:, 0] != tris[:, 1]) & (tris[:, 1] != tris[:, 2]) & (tris[:, 0] != tris[:, 2])
        return unique.astype(np.float64), tris[keep].astype(np.int64)

    def transformed(self, scale: np.ndarray, offset: np.ndarray) -> TexturedMesh:
        """``vertices * scale + offset`` (per-axis scale), normals kept perpendicular."""
        scale = np.asarray(scale, dtype=float)
        normals = None
        if self.normals is not None:
            normals = self.normals / scale
            normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
        tris = self.triangles
        if np.prod(np.sign(scale)) < 0:  # a mirror flips the winding
            tris = tris[:, ::-1].copy()
        return TexturedMesh(
            self.vertices * scale + offset,
            tris,
            self.uvs,
            normals,
            self.atlas_size,
            self.texture_file,
            [p.copy() for p in self.parts],
        )


@dataclass
class ObjectGeometry:
    """An object's visual mesh and collision shape, both in the object frame.

    ``collision`` is ``"box"`` (``half_extents``), ``"cylinder"`` (``radius``, ``height``,
    axis z), ``"sphere"`` (``radius``) or ``"mesh"`` (``collision_mesh``: a convex hull per
    part, as pybullet builds from an OBJ).
    """

    visual: TexturedMesh
    collision: str
    half_extents: tuple[float, float, float] | None = None
    radius: float | None = None
    height: float | None = None
    collision_mesh: TexturedMesh | None = None

    def support_vertices(self) -> np.ndarray:
        """Points whose hull is the collision shape (exact for boxes and meshes; curved
        primitives sampled as finely as their visual mesh)."""
        if self.collision == "box":
            assert self.half_extents is not None
            corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1], indexing="ij"))
            return corners.reshape(3, -1).T * np.asarray(self.half_extents)
        if self.collision == "mesh":
            assert self.collision_mesh is not None
            return self.collision_mesh.vertices
        return self.visual.vertices

    def rest_offset_z(self, R_table_obj: np.ndarray) -> float:  # noqa: N803
        """Height of the object frame above the table when resting with orientation ``R``."""
        if self.collision == "sphere":
            assert self.radius is not None
            return self.radius
        if self.collision == "cylinder":  # exact for the true cylinder
            assert self.radius is not None and self.height is not None
            c = abs(R_table_obj[2, 2])
            return self.height / 2 * c + self.radius * math.sqrt(max(0.0, 1 - c * c))
        return float(-(self.support_vertices() @ R_table_obj[2, :]).min())


# ------------------------------------------------------------------------------ the atlas


def _pack(rects_px: list[tuple[int, int]]) -> tuple[list[tuple[int, int]], int, int]:
    """Shelf-pack rectangles (w, h); returns their top-left corners and the atlas size."""
    pad = ATLAS_PADDING_PX
    total = sum((w + pad) * (h + pad) for w, h in rects_px)
    width = max(max(w for w, _ in rects_px) + 2 * pad, int(math.ceil(math.sqrt(total) * 1.2)))
    order = sorted(range(len(rects_px)), key=lambda i: -rects_px[i][1])
    pos: list[tuple[int, int]] = [(0, 0)] * len(rects_px)
    x = y = pad
    row_h = 0
    for i in order:
        w, h = rects_px[i]
        if x + w + pad > width:
            x, y, row_h = pad, y + row_h + pad, 0
        pos[i] = (x, y)
        x += w + pad
        row_h = max(row_h, h)
    return pos, texture_side(width), texture_side(y + row_h + pad)


class _Atlas:
    """Regions of one texture for a set of faces of known physical size (metres)."""

    def __init__(self, sizes_m: list[tuple[float, float]], px_per_m: float):
        longest = max(max(s) for s in sizes_m)
        density = min(px_per_m, (MAX_ATLAS_PX / 2 - 4 * ATLAS_PADDING_PX) / longest)
        self.rects = [(max(4, round(w * density)), max(4, round(h * density))) for w, h in sizes_m]
        self.pos, self.width, self.height = _pack(self.rects)

    def uv(self, region: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Atlas UVs of face coordinates (a right, b up) in [0, 1]^2 of ``region``."""
        (x0, y0), (w, h) = self.pos[region], self.rects[region]
        px = x0 + np.asarray(a) * w
        py = y0 + (1.0 - np.asarray(b)) * h
        return np.column_stack([px / self.width, 1.0 - py / self.height])

    @property
    def size(self) -> tuple[int, int]:
        return self.width, self.height


# ------------------------------------------------------------------------------ primitives

# Box faces: (outward normal, u axis, v axis) with u x v = n, so textures read unmirrored.
_BOX_FACES = (
    ((0, 0, 1), (1, 0, 0), (0, 1, 0)),
    ((0, 0, -1), (1, 0, 0), (0, -1, 0)),
    ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
    ((-1, 0, 0), (0, -1, 0), (0, 0, 1)),
    ((0, 1, 0), (-1, 0, 0), (0, 0, 1)),
    ((0, -1, 0), (1, 0, 0), (0, 0, 1)),
)


def box_mesh(size: tuple[float, float, float], px_per_m: float) -> TexturedMesh:
    """A box of ``size`` (x, y, z) centred at the origin, one atlas region per face."""
    half = np.asarray(size, dtype=float) / 2
    faces = [(np.array(n, float), np.array(u, float), np.array(v, float)) for n, u, v in _BOX_FACES]
    sizes = [(2 * float(abs(u) @ half), 2 * float(abs(v) @ half)) for _, u, v in faces]
    atlas = _Atlas(sizes, px_per_m)
    verts, uvs, norms, tris = [], [], [], []
    a = np.array([0.0, 1.0, 1.0, 0.0])
    b = np.array([0.0, 0.0, 1.0, 1.0])
    for k, (n, u, v) in enumerate(faces):
        hu, hv, hn = abs(u) @ half, abs(v) @ half, abs(n) @ half
        corners = n * hn + np.outer(2 * a - 1, u * hu) + np.outer(2 * b - 1, v * hv)
        base = 4 * k
        verts.append(corners)
        uvs.append(atlas.uv(k, a, b))
        norms.append(np.tile(n, (4, 1)))
        tris += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    return TexturedMesh(
        np.vstack(verts), np.array(tris, np.int64), np.vstack(uvs), np.vstack(norms), atlas.size
    )


def cylinder_mesh(
    radius: float, height: float, px_per_m: float, segments: int = CYLINDER_SEGMENTS
) -> TexturedMesh:
    """A cylinder along z centred at the origin: side, top and bottom in separate regions."""
    atlas = _Atlas(
        [(2 * math.pi * radius, height), (2 * radius, 2 * radius), (2 * radius, 2 * radius)],
        px_per_m,
    )
    t = np.linspace(0.0, 1.0, segments + 1)  # seam vertex duplicated
    ang = 2 * math.pi * t
    ring = np.column_stack([np.cos(ang), np.sin(ang)])
    hz = height / 2
    # Side: increasing angle runs along u (the tangent x z = the outward normal).
    bottom = np.column_stack([radius * ring, np.full(segments + 1, -hz)])
    top = np.column_stack([radius * ring, np.full(segments + 1, hz)])
    side_v = np.vstack([bottom, top])
    side_uv = np.vstack([atlas.uv(0, t, np.zeros_like(t)), atlas.uv(0, t, np.ones_like(t))])
    side_n = np.vstack([np.column_stack([ring, np.zeros(segments + 1)])] * 2)
    i = np.arange(segments)
    n1 = segments + 1
    side_t = np.vstack(
        [np.column_stack([i, i + 1, n1 + i + 1]), np.column_stack([i, n1 + i + 1, n1 + i])]
    )
    parts_v, parts_uv, parts_n, parts_t = [side_v], [side_uv], [side_n], [side_t]
    offset = len(side_v)
    for region, z, sign in ((1, hz, 1.0), (2, -hz, -1.0)):
        rim = ring[:-1]
        cap_v = np.vstack([[0.0, 0.0, z], np.column_stack([radius * rim, np.full(segments, z)])])
        a = 0.5 + cap_v[:, 0] / (2 * radius)
        b = 0.5 + sign * cap_v[:, 1] / (2 * radius)  # bottom: v along -y, seen from below
        j = np.arange(segments)
        k = (j + 1) % segments
        tri = (
            np.column_stack([np.zeros(segments, int), 1 + j, 1 + k])
            if sign > 0
            else np.column_stack([np.zeros(segments, int), 1 + k, 1 + j])
        )
        parts_v.append(cap_v)
        parts_uv.append(atlas.uv(region, a, b))
        parts_n.append(np.tile([0.0, 0.0, sign], (segments + 1, 1)))
        parts_t.append(tri + offset)
        offset += len(cap_v)
    return TexturedMesh(
        np.vstack(parts_v),
        np.vstack(parts_t).astype(np.int64),
        np.vstack(parts_uv),
        np.vstack(parts_n),
        atlas.size,
    )


def sphere_mesh(
    radius: float, px_per_m: float, segments: int = SPHERE_SEGMENTS, rings: int = SPHERE_RINGS
) -> TexturedMesh:
    """A UV sphere centred at the origin, textured latitude-longitude."""
    atlas = _Atlas([(2 * math.pi * radius, math.pi * radius)], px_per_m)
    a = np.linspace(0.0, 1.0, segments + 1)
    b = np.linspace(0.0, 1.0, rings + 1)
    A, B = np.meshgrid(a, b)  # row j = latitude from the south pole
    theta, phi = 2 * math.pi * A, math.pi * B
    n = np.stack([np.sin(phi) * np.cos(theta), np.sin(phi) * np.sin(theta), -np.cos(phi)], -1)
    n = n.reshape(-1, 3)
    idx = np.arange((rings + 1) * (segments + 1)).reshape(rings + 1, segments + 1)
    p00, p01 = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    p10, p11 = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    tris = np.vstack([np.column_stack([p00, p01, p11]), np.column_stack([p00, p11, p10])])
    v = radius * n
    area = np.linalg.norm(
        np.cross(v[tris[:, 1]] - v[tris[:, 0]], v[tris[:, 2]] - v[tris[:, 0]]), axis=1
    )
    tris = tris[area > 1e-12 * radius * radius]  # the poles' degenerate triangles
    return TexturedMesh(v, tris.astype(np.int64), atlas.uv(0, A.ravel(), B.ravel()), n, atlas.size)


def table_mesh(size_x: float, size_y: float, height: float) -> TexturedMesh:
    """The table block centred at the origin: the top face shows the whole texture, the
    sides a thin band along its bottom edge."""
    half = np.array([size_x / 2, size_y / 2, height / 2])
    verts, uvs, norms, tris = [], [], [], []
    a = np.array([0.0, 1.0, 1.0, 0.0])
    b = np.array([0.0, 0.0, 1.0, 1.0])
    for k, (n, u, v) in enumerate(_BOX_FACES):
        n, u, v = np.array(n, float), np.array(u, float), np.array(v, float)
        hu, hv, hn = abs(u) @ half, abs(v) @ half, abs(n) @ half
        corners = n * hn + np.outer(2 * a - 1, u * hu) + np.outer(2 * b - 1, v * hv)
        verts.append(corners)
        uvs.append(np.column_stack([a, b]) if k == 0 else np.column_stack([a, 0.02 * b]))
        norms.append(np.tile(n, (4, 1)))
        base = 4 * k
        tris += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    return TexturedMesh(
        np.vstack(verts), np.array(tris, np.int64), np.vstack(uvs), np.vstack(norms)
    )


# ------------------------------------------------------------------------------- the room

#: Thickness (m) of the collision boxes behind the room's visible faces: the floor slab, the
#: walls and the ceiling.
ROOM_SHELL_THICKNESS = 0.1


@dataclass
class StaticPart:
    """A static body of the room, posed at ``T_world_part``: its visual mesh and collision
    boxes (``(centre, half_extents)``, axis-aligned in the part's frame) and its texture:
    ``texture`` drawn as an image of ``texture_size`` (width, height) at ``px_per_m``, of which
    the part shows the columns ``columns`` (walls of one texture share an image), or all of it."""

    name: str
    visual: TexturedMesh
    boxes: list[tuple[tuple[float, float, float], tuple[float, float, float]]]
    T_world_part: np.ndarray
    texture: TextureSpec
    texture_size: tuple[int, int]
    px_per_m: float
    columns: tuple[int, int] | None = None


def rectangle_mesh(origin, u, v) -> TexturedMesh:
    """The rectangle ``origin + a u + b v`` (a, b in [0, 1]) with UVs (a, b): its texture's
    left edge along ``v`` at ``origin``, its top row at ``origin + v``; it faces ``u x v``
    (the texture reads unmirrored from there)."""
    o, u, v = (np.asarray(x, dtype=float) for x in (origin, u, v))
    n = np.cross(u, v)
    n /= np.linalg.norm(n)
    a = np.array([0.0, 1.0, 1.0, 0.0])
    b = np.array([0.0, 0.0, 1.0, 1.0])
    return TexturedMesh(
        o + np.outer(a, u) + np.outer(b, v),
        np.array([[0, 1, 2], [0, 2, 3]], np.int64),
        np.column_stack([a, b]),
        np.tile(n, (4, 1)),
    )


def room_parts(room: RoomSpec, table_height: float, px_per_m: float) -> list[StaticPart]:
    """The room's static bodies in creation order: floor, the walls (south, west, north,
    east: -y, -x, +y, +x), the ceiling when it has one, then the furniture.

    Room frame: the floor's centre (``room.center`` at z = -table_height), axes along the
    table's. The floor, wall and ceiling textures are drawn at ``px_per_m``, lowered so that
    no image side exceeds :data:`MAX_ATLAS_PX`; each wall's texture width is rounded to
    :data:`TEXTURE_SIDE_MULTIPLE`. Furniture boxes are atlased like objects' boxes.
    """
    sx, sy = room.size
    h = room.height
    t = ROOM_SHELL_THICKNESS
    density = min(px_per_m, MAX_ATLAS_PX / max(sx, sy, h))
    T_room = np.eye(4)
    T_room[:3, 3] = [room.center[0], room.center[1], -table_height]
    x0, x1, y0, y1 = -sx / 2, sx / 2, -sy / 2, sy / 2
    floor_px = (texture_side(sx * density), texture_side(sy * density))
    parts = [
        StaticPart(
            "floor",
            rectangle_mesh((x0, y0, 0.0), (sx, 0, 0), (0, sy, 0)),
            [((0.0, 0.0, -t / 2), (sx / 2 + t, sy / 2 + t, t / 2))],
            T_room,
            room.floor_texture,
            floor_px,
            density,
        )
    ]
    # Walls seen from inside, the strip running clockwise seen from above (so that it reads
    # left to right from inside): (name, start corner, direction, length, collision box).
    walls = (  # in the order of scene.WALL_SIDES
        ("south", (x1, y0), (-1.0, 0.0), sx, ((0, y0 - t / 2), (sx / 2 + t, t / 2))),
        ("west", (x0, y0), (0.0, 1.0), sy, ((x0 - t / 2, 0), (t / 2, sy / 2 + t))),
        ("north", (x0, y1), (1.0, 0.0), sx, ((0, y1 + t / 2), (sx / 2 + t, t / 2))),
        ("east", (x1, y1), (0.0, -1.0), sy, ((x1 + t / 2, 0), (t / 2, sy / 2 + t))),
    )
    # Walls of the same texture share a strip of their widths, side by side in this order.
    widths = [texture_side(length * density) for *_, length, _ in walls]
    specs = [room.texture_of_wall(side) for side, *_ in walls]
    strip_width = {spec: 0 for spec in specs}
    columns = []
    for spec, w in zip(specs, widths, strict=True):
        columns.append((strip_width[spec], strip_width[spec] + w))
        strip_width[spec] += w
    strip_height = texture_side(h * density)
    for (side, (cx, cy), (dx, dy), length, (centre, half)), spec, cols in zip(
        walls, specs, columns, strict=True
    ):
        parts.append(
            StaticPart(
                f"wall_{side}",
                rectangle_mesh((cx, cy, 0.0), (dx * length, dy * length, 0.0), (0, 0, h)),
                [((centre[0], centre[1], h / 2), (half[0], half[1], h / 2))],
                T_room,
                spec,
                (strip_width[spec], strip_height),
                density,
                cols,
            )
        )
    if room.ceiling_texture is not None:
        parts.append(
            StaticPart(
                "ceiling",
                rectangle_mesh((x0, y1, h), (sx, 0, 0), (0, -sy, 0)),  # seen from below
                [((0.0, 0.0, h + t / 2), (sx / 2 + t, sy / 2 + t, t / 2))],
                T_room,
                room.ceiling_texture,
                floor_px,
                density,
            )
        )
    for item in room.furniture:
        mesh = box_mesh(item.size, px_per_m)
        T = np.eye(4)
        c, s = math.cos(item.yaw), math.sin(item.yaw)
        T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
        T[:3, 3] = [item.x, item.y, -table_height + item.size[2] / 2]
        half = tuple(float(v) / 2 for v in item.size)
        assert mesh.atlas_size is not None
        parts.append(
            StaticPart(
                f"furniture_{item.name}",
                mesh,
                [((0.0, 0.0, 0.0), half)],
                T,
                item.texture,
                mesh.atlas_size,
                px_per_m,
            )
        )
    return parts


# ------------------------------------------------------------------------------- OBJ files


def load_obj(path: Path) -> TexturedMesh:
    """Read a Wavefront OBJ: positions, UVs, normals, polygons (fan-triangulated), its
    objects (``o``/``g``, kept as parts) and the first material's ``map_Kd`` texture."""
    path = Path(path)
    try:
        lines = path.read_text(errors="replace").splitlines()
    except OSError as exc:
        raise SceneError(path, f"cannot read the mesh ({exc})") from None
    pos: list[list[float]] = []
    tex: list[list[float]] = []
    nrm: list[list[float]] = []
    corners: dict[tuple[int, int, int], int] = {}
    out_v: list[int] = []
    out_t: list[int] = []
    out_n: list[int] = []
    tris: list[list[int]] = []
    part_of_tri: list[int] = []
    part = 0
    mtllib: str | None = None
    material: str | None = None

    def index(token: str, count: int, lineno: int) -> int:
        i = int(token)
        i = i - 1 if i > 0 else count + i
        if not 0 <= i < count:
            raise SceneError(path, f"line {lineno}: index {token} out of range")
        return i

    for lineno, raw in enumerate(lines, 1):
        parts = raw.split("#", 1)[0].split()
        if not parts:
            continue
        tag, args = parts[0], parts[1:]
        try:
            if tag in ("v", "vn") and len(args) < 3:
                raise ValueError(tag)
            if tag == "v":
                pos.append([float(x) for x in args[:3]])
            elif tag == "vt":
                tex.append([float(x) for x in (args + ["0", "0"])[:2]])
            elif tag == "vn":
                nrm.append([float(x) for x in args[:3]])
            elif tag in ("o", "g"):
                if part_of_tri and part_of_tri[-1] == part:  # faces so far: a new part
                    part += 1
            elif tag == "mtllib" and args:
                mtllib = mtllib or " ".join(args)
            elif tag == "usemtl" and args:
                material = material or args[0]
            elif tag == "f":
                ids = []
                for tok in args:
                    fields = (tok.split("/") + ["", ""])[:3]
                    key = (
                        index(fields[0], len(pos), lineno),
                        index(fields[1], len(tex), lineno) if fields[1] else -1,
                        index(fields[2], len(nrm), lineno) if fields[2] else -1,
                    )
                    if key not in corners:
                        corners[key] = len(out_v)
                        out_v.append(key[0])
                        out_t.append(key[1])
                        out_n.append(key[2])
                    ids.append(corners[key])
                for k in range(1, len(ids) - 1):
                    tris.append([ids[0], ids[k], ids[k + 1]])
                    part_of_tri.append(part)
        except ValueError:
            raise SceneError(path, f"line {lineno}: malformed {tag!r} record") from None
    if not tris:
        raise SceneError(path, "the mesh has no faces")
    vertices = np.asarray(pos, float)[out_v]
    uvs = None
    if tex and all(t >= 0 for t in out_t):
        uvs = np.asarray(tex, float)[out_t]
    normals = None
    if nrm and all(n >= 0 for n in out_n):
        normals = np.asarray(nrm, float)[out_n]
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    triangles = np.asarray(tris, np.int64)
    part_arr = np.asarray(part_of_tri)
    parts = [np.unique(triangles[part_arr == p]) for p in np.unique(part_arr)]
    texture = _material_texture(path, mtllib, material)
    return TexturedMesh(vertices, triangles, uvs, normals, None, texture, parts)


def _material_texture(obj_path: Path, mtllib: str | None, material: str | None) -> Path | None:
    if mtllib is None:
        return None
    mtl = obj_path.parent / mtllib
    if not mtl.is_file():
        return None
    current = None
    for raw in mtl.read_text(errors="replace").splitlines():
        parts = raw.split("#", 1)[0].split()
        if len(parts) < 2:
            continue
        if parts[0] == "newmtl":
            current = parts[1]
        elif parts[0] == "map_Kd" and (material is None or current == material):
            texture = obj_path.parent / parts[-1]
            return texture if texture.is_file() else None
    return None


def write_obj(mesh: TexturedMesh, path: Path) -> None:
    """Write ``mesh`` as OBJ (one ``o`` per part when it has parts, for convex hulls)."""
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in mesh.vertices]
    if mesh.uvs is not None:
        lines += [f"vt {u:.9g} {v:.9g}" for u, v in mesh.uvs]
    if mesh.normals is not None:
        lines += [f"vn {x:.6g} {y:.6g} {z:.6g}" for x, y, z in mesh.normals]

    def corner(i: int) -> str:
        i += 1
        if mesh.uvs is not None and mesh.normals is not None:
            return f"{i}/{i}/{i}"
        if mesh.uvs is not None:
            return f"{i}/{i}"
        if mesh.normals is not None:
            return f"{i}//{i}"
        return str(i)

    groups = [np.arange(len(mesh.triangles))]
    if len(mesh.parts) > 1:
        in_part = [np.isin(mesh.triangles[:, 0], p) for p in mesh.parts]
        groups = [np.flatnonzero(m) for m in in_part]
    for g, tri_ids in enumerate(groups):
        if len(groups) > 1:
            lines.append(f"o part{g}")
        lines += ["f " + " ".join(corner(int(i)) for i in mesh.triangles[t]) for t in tri_ids]
    path.write_text("\n".join(lines) + "\n")


# -------------------------------------------------------------------------- object meshes


def object_geometry(obj: ObjectSpec, base_dir: Path, px_per_m: float = 1000.0) -> ObjectGeometry:
    """The visual mesh and collision shape of a scene object, in its object frame."""
    if obj.kind == "box":
        assert obj.size is not None
        return ObjectGeometry(
            box_mesh(obj.size, px_per_m), "box", half_extents=tuple(s / 2 for s in obj.size)
        )
    if obj.kind == "cylinder":
        assert obj.radius is not None and obj.height is not None
        return ObjectGeometry(
            cylinder_mesh(obj.radius, obj.height, px_per_m),
            "cylinder",
            radius=obj.radius,
            height=obj.height,
        )
    if obj.kind == "sphere":
        assert obj.radius is not None
        return ObjectGeometry(sphere_mesh(obj.radius, px_per_m), "sphere", radius=obj.radius)
    from gtsam_ip.sim.scene import resolve_asset

    assert obj.mesh is not None
    scale = np.asarray(obj.scale or (1.0, 1.0, 1.0), dtype=float)
    raw = load_obj(resolve_asset(obj.mesh, base_dir))
    scaled = raw.transformed(scale, np.zeros(3))
    centre = (scaled.vertices.min(axis=0) + scaled.vertices.max(axis=0)) / 2
    visual = scaled.transformed(np.ones(3), -centre)
    if obj.collision_mesh is not None:
        collision = load_obj(resolve_asset(obj.collision_mesh, base_dir))
        collision = collision.transformed(scale, -centre)
    else:
        collision = visual
    return ObjectGeometry(visual, "mesh", collision_mesh=collision)


def initial_pose(obj: ObjectSpec, geometry: ObjectGeometry) -> np.ndarray:
    """T_world_obj of an object placed at its scene pose, resting on the table (z = 0)."""
    R = obj.R_table_obj
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = [obj.x, obj.y, geometry.rest_offset_z(R)]
    return T
