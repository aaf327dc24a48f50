"""The pybullet world of a scene: table, objects, the pusher (a finger or the Fetch's arm),
settling, pushing, rendering.

One :class:`World` owns one pybullet DIRECT client and a temporary folder for the OBJ and PNG
files it writes; :meth:`World.close` (or ``with``) disconnects and removes both. The world
frame is the scene's table frame (origin at the centre of the table top, z up). A scene's
``room`` (floor, walls, ceiling, furniture) becomes static bodies, background in the masks.

Determinism: a fixed time step and solver iteration count, deterministic overlapping pairs,
textures and bodies created in a fixed order, noise drawn from a Generator seeded by ``seed``,
planned push angles from one seeded by the scene's ``push_seed``: the same scene, seed and
renderer give the same frames bit for bit.

The step-wise API, for scripts and a closed loop alike, one action at a time: :meth:`push`
(a scene push spec or a ready :class:`~gtsam_ip.robot.push.PushPlan`), :meth:`plan_push`,
:meth:`move_arm`, :meth:`tuck`, :meth:`set_gripper`, :meth:`grasp`, :meth:`step`,
:meth:`settle` and :meth:`render` (a frame now). The pusher is an
:class:`~gtsam_ip.sim.actuators.Actuator` (the scene's ``pusher``): the finger, or the Fetch
loaded from its URDF (its pixels are :data:`ROBOT_MASK_VALUE` in the instance mask, and every
frame's ground truth carries its joint positions).
"""

from __future__ import annotations

import logging
import math
import re
import tempfile
import threading
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gtsam_ip.config import ConfigSection, FieldValueError, bounded
from gtsam_ip.errors import ConfigError, SceneError
from gtsam_ip.geometry import T_from_xyz_quat, T_to_xyz_quat
from gtsam_ip.sim import camera, head, meshes, textures
from gtsam_ip.sim.actuators import (
    FINGER_MASK_VALUE,
    ROBOT_MASK_VALUE,
    Actuator,
    FetchArm,
    Finger,
    GraspResult,
    PushResult,
    push_steps,
)
from gtsam_ip.sim.head import HeadMoveResult
from gtsam_ip.sim.noise import NoiseConfig, SensorNoise
from gtsam_ip.sim.scene import (
    ROBOT_JOINT_NAMES,
    HeadMoveSpec,
    ObjectPushSpec,
    ObjectSpec,
    PushSpec,
    Scene,
    ScriptStep,
    TextureSpec,
)
from gtsam_ip.types import DEFAULT_FRAME_ID, FrameGroundTruth, ObjectInfo, RGBDFrame

if TYPE_CHECKING:
    from gtsam_ip.robot.config import RobotConfig
    from gtsam_ip.robot.push import PushPlan

__all__ = [
    "FINGER_MASK_VALUE",
    "ROBOT_MASK_VALUE",
    "RENDERERS",
    "GraspResult",
    "HeadMoveResult",
    "PushResult",
    "World",
    "WorldConfig",
    "check_overlaps",
    "push_render_steps",
    "push_steps",
]

log = logging.getLogger(__name__)

RENDERERS = ("auto", "egl", "tiny")

# pybullet's EGL plugin holds one OpenGL context per process: loading it into a second client
# while the first still renders makes both use the newer client's texture slots (measured:
# the first world rendered the second's textures, and stayed broken after the second closed).
# So one World at a time renders with EGL; the clients that do are listed here.
_EGL_CLIENTS: set[int] = set()
_EGL_LOCK = threading.Lock()


@dataclass(frozen=True)
class WorldConfig(ConfigSection):
    """Physics, pusher and rendering parameters of the simulated world."""

    time_step_s: float = bounded(1.0 / 240.0, 1e-4, 0.02, doc="physics time step (s)")
    solver_iterations: int = bounded(50, 1, 1000, doc="constraint solver iterations per step")
    settle_linear_speed: float = bounded(
        0.002, 0.0, 1.0, doc="an object is at rest below this speed of its origin (m/s)"
    )
    settle_angular_speed: float = bounded(
        0.02, 0.0, 10.0, doc="an object is at rest below this angular speed (rad/s)"
    )
    settle_hold_s: float = bounded(
        0.1, 0.0, 5.0, doc="every object must stay at rest this long to count as settled (s)"
    )
    settle_max_s: float = bounded(5.0, 0.0, 60.0, doc="settling gives up after this long (s)")
    overlap_tolerance_m: float = bounded(
        0.001, 0.0, 0.05, doc="initial penetration between objects above this is an error (m)"
    )
    fallen_below_m: float = bounded(
        0.05, 0.0, 10.0, doc="an object whose origin drops this far below the table top fell off"
    )
    finger_radius_m: float = bounded(0.01, 0.002, 0.05, doc="pusher finger radius (m)")
    finger_length_m: float = bounded(0.03, 0.005, 0.3, doc="pusher finger length (m)")
    finger_mass_kg: float = bounded(0.2, 0.01, 10.0, doc="pusher finger mass (kg)")
    finger_friction: float = bounded(0.5, 0.0, 10.0, doc="pusher lateral friction coefficient")
    finger_max_force_n: float = bounded(
        50.0, 0.1, 10000.0, doc="force bound of the constraint that drives the finger (N)"
    )
    finger_vertical_speed: float = bounded(
        0.2, 0.01, 2.0, doc="speed of lowering and lifting the finger (m/s)"
    )
    finger_clearance_m: float = bounded(
        0.05, 0.0, 1.0, doc="the finger travels this far above the tallest object (m)"
    )
    park_distance_m: float = bounded(
        100.0, 1.0, 1e4, doc="idle finger parked this high above the table, beyond far_m (m)"
    )
    texture_px_per_m: float = bounded(
        1000.0, 50.0, 10000.0, doc="texel density of object textures (texels per metre)"
    )
    table_texture_px_per_m: float = bounded(
        500.0, 10.0, 10000.0, doc="texel density of the table top texture (texels per metre)"
    )
    room_texture_px_per_m: float = bounded(
        200.0,
        10.0,
        2000.0,
        doc="texel density of the room's floor, wall, ceiling and furniture textures "
        "(texels per metre; 200 keeps a 5 x 4 m room's textures near 5 Mtexels)",
    )
    mesh_texture_px: int = bounded(
        1024, 16, 8192, doc="side of procedural textures on meshes with their own UVs (px)"
    )
    arm_position_gain: float = bounded(
        0.3,
        0.001,
        1.0,
        doc="position gain of the Fetch's joint position controllers (pybullet's, per step)",
    )
    arm_velocity_gain: float = bounded(
        1.0, 0.0, 10.0, doc="velocity gain of the Fetch's joint position controllers"
    )
    gripper_force_n: float = bounded(
        60.0, 0.1, 1000.0, doc="force limit of each gripper finger's motor (N; the Fetch's 60 N)"
    )
    gripper_hold_s: float = bounded(
        0.25, 0.0, 5.0, doc="the fingers keep pushing this long after their move (s)"
    )
    grasp_min_gap_m: float = bounded(
        0.003,
        0.0,
        0.05,
        doc="a closed grasp holds something when each finger stays this far open (m)",
    )
    robot_friction: float = bounded(
        0.5, 0.0, 10.0, doc="lateral friction coefficient of every Fetch link"
    )
    near_m: float = bounded(0.05, 0.001, 10.0, doc="near clip plane (m)")
    far_m: float = bounded(10.0, 0.1, 1000.0, doc="far clip plane (m); farther is background")

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.near_m >= self.far_m:
            raise FieldValueError("WorldConfig", "near_m", f"= {self.near_m} must be below far_m")
        if self.park_distance_m <= self.far_m:
            raise ConfigError(
                f"WorldConfig.park_distance_m = {self.park_distance_m} must exceed far_m "
                f"= {self.far_m} so that the parked finger is never rendered"
            )


def push_render_steps(
    push: PushSpec | ObjectPushSpec, interval_s: float, time_step_s: float
) -> list[int]:
    """Steps of a push's motion after which a during-push frame is rendered: every
    ``interval_s`` of motion, not at its end (the after-push frame follows anyway)."""
    every = max(1, round(interval_s / time_step_s))
    return list(range(every, push_steps(push, time_step_s), every))


class World:
    """A scene instantiated in pybullet, settled and ready to push and render.

    ``renderer``: ``"egl"`` (EGL plugin, fails if unavailable), ``"tiny"`` (TinyRenderer) or
    ``"auto"`` (EGL when available). ``noise`` None renders clean images. ``robot_config``
    (default :data:`gtsam_ip.robot.config.DEFAULT_ROBOT_CONFIG`): the arm's IK, collision,
    motion and push settings (``pusher: arm`` scenes).
    """

    def __init__(
        self,
        scene: Scene,
        renderer: str = "auto",
        seed: int = 0,
        noise: NoiseConfig | None = None,
        config: WorldConfig | None = None,
        robot_config: RobotConfig | None = None,
    ):
        p = camera.import_pybullet()

        if renderer not in RENDERERS:
            raise ConfigError(f"renderer = {renderer!r} is not one of {', '.join(RENDERERS)}")
        self.scene = scene
        self.config = config or WorldConfig()
        self.seed = int(seed)
        self.noise_config = noise or NoiseConfig(enabled=False)
        self._noise = SensorNoise(self.noise_config, scene.intrinsics.fx)
        self._rng = np.random.default_rng(self.seed)
        self._tmp = tempfile.TemporaryDirectory(prefix="gtsam_ip_world_")
        self._dir = Path(self._tmp.name)
        self._p = p
        self.sim_time_s = 0.0
        self._fallen: set[str] = set()
        self._set_aside: set[str] = set()
        self._texture_count = 0
        with camera.suppress_c_stdout():
            self.client = p.connect(p.DIRECT)
        # Disconnects and deletes the files even when close() is never called.
        self._finalizer = weakref.finalize(self, _release, p, self.client, self._tmp)
        try:
            self.renderer = self._load_renderer(renderer)
            self._configure_physics()
            self.geometries = [
                meshes.object_geometry(o, scene.base_dir, self.config.texture_px_per_m)
                for o in scene.objects
            ]
            self.room_parts = (
                []
                if scene.room is None
                else meshes.room_parts(
                    scene.room, scene.table.height, self.config.room_texture_px_per_m
                )
            )
            texture_ids = self._load_textures()  # before any body (pybullet texture-id bug)
            n = len(scene.objects)
            self.table_id = self._create_table(texture_ids[0])
            self.object_ids = [
                self._create_object(i, obj, texture_ids[i + 1])
                for i, obj in enumerate(scene.objects)
            ]
            self.push_rng = np.random.default_rng(scene.push_seed)
            self.actuator: Actuator = self._create_actuator(robot_config)
            self._init_head(robot_config)
            # The room after everything else: the other bodies keep their ids without it.
            self.room_ids = [
                self._create_room_part(part, tid)
                for part, tid in zip(self.room_parts, texture_ids[n + 1 :], strict=True)
            ]
            if isinstance(self.actuator, FetchArm) and self.room_ids:
                self._fit_robot_in_room(self.actuator.body)
                self.actuator.set_room(self.room_parts)  # pushes are checked against it
            self._check_far_plane()
            _raise_on_overlaps(
                p, self.client, scene, self.object_ids, self.config.overlap_tolerance_m
            )
            bodies = [self.table_id, *self.actuator.bodies, *self.object_ids, *self.room_ids]
            lut = np.full(max(bodies) + 2, -1, np.int32)
            for body in self.actuator.bodies:
                lut[body + 1] = self.actuator.mask_value
            for index, body in enumerate(self.object_ids):
                lut[body + 1] = index
            self._mask_lut = lut
            self.settle()
            self.sim_time_s = 0.0
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------------------ set-up

    def _load_renderer(self, requested: str) -> str:
        if requested == "tiny":
            return "tiny"
        with _EGL_LOCK:
            if _EGL_CLIENTS:
                if requested == "egl":
                    raise ConfigError(
                        "renderer = 'egl': another World in this process renders with EGL, and "
                        "pybullet's EGL plugin supports one at a time (close it, or use 'tiny')"
                    )
                log.warning(
                    "another World in this process renders with EGL; this one uses TinyRenderer"
                )
                return "tiny"
            used = camera.load_renderer(self.client)
            if used == "egl":
                _EGL_CLIENTS.add(self.client)
        if requested == "egl" and used != "egl":
            raise ConfigError(
                "renderer = 'egl': the EGL renderer plugin cannot be loaded here "
                "(use renderer 'tiny' or 'auto')"
            )
        return used

    def _configure_physics(self) -> None:
        p, c = self._p, self.client
        p.setGravity(0.0, 0.0, -9.81, physicsClientId=c)
        p.setPhysicsEngineParameter(
            fixedTimeStep=self.config.time_step_s,
            numSolverIterations=self.config.solver_iterations,
            numSubSteps=0,
            deterministicOverlappingPairs=1,
            physicsClientId=c,
        )

    def _texture_image(
        self,
        spec: TextureSpec,
        size: tuple[int, int] | None,
        geometry: meshes.ObjectGeometry | None,
        px_per_m: float,
    ) -> Path | None:
        """Write the texture image of a surface into the world's folder; None for flat colour.

        Every image is re-encoded with sides that are multiples of 4 (EGL upload alignment).
        """
        image = self._texture_array(spec, size, geometry, px_per_m)
        return None if image is None else self._write_texture(image)

    def _texture_array(
        self,
        spec: TextureSpec,
        size: tuple[int, int] | None,
        geometry: meshes.ObjectGeometry | None,
        px_per_m: float,
    ) -> np.ndarray | None:
        """The texture image of a surface (see :meth:`_texture_image`); None for flat colour."""
        if spec.type == "none":
            return None
        if geometry is not None and geometry.visual.uvs is None:
            raise SceneError(
                self.scene.label,
                f"texture type {spec.type!r} needs texture coordinates, and the mesh has none",
            )
        if spec.type == "mesh":
            assert geometry is not None
            if geometry.visual.texture_file is None:
                raise SceneError(
                    self.scene.label,
                    "texture type 'mesh': the mesh's material names no texture image (map_Kd)",
                )
            return textures.image_texture(geometry.visual.texture_file)
        if spec.type == "image" and size is None:  # a mesh's own UVs span the whole image
            return textures.image_texture(self.scene.resolve(spec.path or ""))
        if spec.type == "image":
            return textures.image_texture(self.scene.resolve(spec.path or ""), *size)
        if size is None:  # a mesh with its own UVs
            side = meshes.texture_side(self.config.mesh_texture_px)
            size = (side, side)
        assert spec.seed is not None and spec.style is not None
        return textures.procedural_texture(size[0], size[1], spec.seed, spec.style, px_per_m)

    def _write_texture(self, image: np.ndarray) -> Path:
        path = self._dir / f"texture{self._texture_count}.png"
        self._texture_count += 1
        textures.write_png(image, path)
        return path

    def _room_texture_images(self) -> list[Path | None]:
        """Texture images of the room's parts; the walls' columns of their shared strip."""
        images: list[Path | None] = []
        strips: dict[tuple, np.ndarray | None] = {}
        for part in self.room_parts:
            key = (part.texture, part.texture_size, part.px_per_m)
            if part.columns is None or key not in strips:
                image = self._texture_array(part.texture, part.texture_size, None, part.px_per_m)
                if part.columns is not None:
                    strips[key] = image
            else:
                image = strips[key]
            if image is not None and part.columns is not None:
                image = np.ascontiguousarray(image[:, part.columns[0] : part.columns[1]])
            images.append(None if image is None else self._write_texture(image))
        return images

    def _load_textures(self) -> list[int]:
        """pybullet texture ids of the table, every object and every room part (-1: flat
        colour)."""
        size_x, size_y = self.scene.table.size
        density = self.config.table_texture_px_per_m
        table_px = (meshes.texture_side(size_x * density), meshes.texture_side(size_y * density))
        images = [self._texture_image(self.scene.table.texture, table_px, None, density)]
        for obj, geometry in zip(self.scene.objects, self.geometries, strict=True):
            images.append(
                self._texture_image(
                    obj.texture, geometry.visual.atlas_size, geometry, self.config.texture_px_per_m
                )
            )
        images += self._room_texture_images()
        ids = []
        for image in images:
            if image is None:
                ids.append(-1)
                continue
            tid = self._p.loadTexture(str(image), physicsClientId=self.client)
            if tid < 0:
                raise SceneError(image, "pybullet cannot load this texture image")
            ids.append(tid)
        return ids

    def _visual(self, mesh: meshes.TexturedMesh, name: str, rgba: list[float]) -> int:
        path = self._dir / f"{name}.obj"
        meshes.write_obj(mesh, path)
        return self._p.createVisualShape(
            self._p.GEOM_MESH, fileName=str(path), rgbaColor=rgba, physicsClientId=self.client
        )

    def _apply_texture(self, body: int, texture_id: int, spec: TextureSpec) -> None:
        p = self._p
        if texture_id >= 0:
            p.changeVisualShape(
                body,
                -1,
                textureUniqueId=texture_id,
                rgbaColor=[1, 1, 1, 1],
                physicsClientId=self.client,
            )
        else:
            color = list(spec.color or (0.7, 0.7, 0.7)) + [1.0]
            p.changeVisualShape(body, -1, rgbaColor=color, physicsClientId=self.client)

    def _create_table(self, texture_id: int) -> int:
        p, c, table = self._p, self.client, self.scene.table
        half = [table.size[0] / 2, table.size[1] / 2, table.height / 2]
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c)
        vis = self._visual(
            meshes.table_mesh(table.size[0], table.size[1], table.height), "table", [1, 1, 1, 1]
        )
        body = p.createMultiBody(0.0, col, vis, [0.0, 0.0, -table.height / 2], physicsClientId=c)
        p.changeDynamics(
            body, -1, lateralFriction=table.friction, restitution=0.0, physicsClientId=c
        )
        self._apply_texture(body, texture_id, table.texture)
        return body

    def _create_object(self, index: int, obj: ObjectSpec, texture_id: int) -> int:
        p, c = self._p, self.client
        geometry = self.geometries[index]
        col = _collision_shape(p, c, geometry, self._dir / f"collision{index}.obj")
        vis = self._visual(geometry.visual, f"object{index}_{_safe(obj.name)}", [1, 1, 1, 1])
        xyz, quat = T_to_xyz_quat(meshes.initial_pose(obj, geometry))
        body = p.createMultiBody(
            baseMass=obj.mass,
            baseCollisionShapeIndex=col,
            baseVisualShapeIndex=vis,
            basePosition=xyz.tolist(),
            baseOrientation=quat.tolist(),
            # The inertial frame at the object frame's origin: pybullet's base pose (the
            # centre-of-mass frame) is then the mesh frame.
            baseInertialFramePosition=[0.0, 0.0, 0.0],
            physicsClientId=c,
        )
        p.changeDynamics(
            body,
            -1,
            lateralFriction=obj.friction,
            rollingFriction=obj.rolling_friction,
            restitution=0.0,
            physicsClientId=c,
        )
        self._apply_texture(body, texture_id, obj.texture)
        return body

    def _create_room_part(self, part: meshes.StaticPart, texture_id: int) -> int:
        """A static body of the room (mass 0): its collision boxes and textured visual."""
        p, c = self._p, self.client
        col = p.createCollisionShapeArray(
            [p.GEOM_BOX] * len(part.boxes),
            halfExtents=[list(half) for _, half in part.boxes],
            collisionFramePositions=[list(centre) for centre, _ in part.boxes],
            physicsClientId=c,
        )
        vis = self._visual(part.visual, f"room_{_safe(part.name)}", [1, 1, 1, 1])
        xyz, quat = T_to_xyz_quat(part.T_world_part)
        body = p.createMultiBody(0.0, col, vis, xyz.tolist(), quat.tolist(), physicsClientId=c)
        p.changeDynamics(body, -1, restitution=0.0, physicsClientId=c)
        self._apply_texture(body, texture_id, part.texture)
        return body

    def _fit_robot_in_room(self, robot: int) -> None:
        """The Fetch (fixed base) and the floor never collide, as without a room (its base's
        collision mesh is 1.4 cm above the floor); SceneError when it touches a wall, the
        ceiling or furniture."""
        p, c = self._p, self.client
        for part, body in zip(self.room_parts, self.room_ids, strict=True):
            if part.name == "floor":
                for link in range(-1, p.getNumJoints(robot, physicsClientId=c)):
                    p.setCollisionFilterPair(robot, body, link, -1, 0, physicsClientId=c)
                continue
            link_name = self._robot_link_touching(robot, body)
            if link_name is not None:
                raise SceneError(
                    self.scene.label,
                    f"robot: the Fetch at rest ({link_name}) touches the room's {part.name}; "
                    "move robot.base",
                )

    def _robot_link_touching(self, robot: int, body: int) -> str | None:
        """The name of a link of ``robot`` in contact with ``body``, None when none is."""
        p, c = self._p, self.client
        pts = p.getClosestPoints(robot, body, 0.0, physicsClientId=c)
        if not pts:
            return None
        link = pts[0][3]
        return (
            "base_link" if link < 0 else p.getJointInfo(robot, link, physicsClientId=c)[12].decode()
        )

    def _check_far_plane(self) -> None:
        """Warn when part of the room can lie beyond the far clip plane (rendered as
        background: no depth, mask -1)."""
        room = self.scene.room
        if room is None:
            return
        diagonal = math.hypot(*room.size, room.height)
        if diagonal > self.config.far_m:
            log.warning(
                "%s: the room's diagonal (%.2f m) exceeds WorldConfig.far_m = %.2f m: its far "
                "parts may render as background",
                self.scene.label,
                diagonal,
                self.config.far_m,
            )

    def _create_actuator(self, robot_config: RobotConfig | None) -> Actuator:
        if self.scene.pusher == "arm":
            from gtsam_ip.robot.config import DEFAULT_ROBOT_CONFIG

            arm = FetchArm(self, robot_config or DEFAULT_ROBOT_CONFIG)
            self._check_robot_clear(arm.body)
            return arm
        return Finger(self)

    def _check_robot_clear(self, body: int) -> None:
        """SceneError when the robot at rest touches the table or an object."""
        others = [("the table", self.table_id)]
        names = self.object_names
        others += [(f"object {n!r}", b) for n, b in zip(names, self.object_ids, strict=True)]
        for name, other in others:
            link_name = self._robot_link_touching(body, other)
            if link_name is not None:
                raise SceneError(
                    self.scene.label,
                    f"robot: the Fetch at rest ({link_name}) touches {name}; move robot.base "
                    "away from the table",
                )

    # ---------------------------------------------------------------------------- dynamics

    def step(self, n: int = 1) -> None:
        """Advance the physics ``n`` fixed time steps (the actuator holds its commands)."""
        for _ in range(n):
            self._p.stepSimulation(physicsClientId=self.client)
            self.sim_time_s += self.config.time_step_s

    def _check_fallen(self) -> None:
        for name, body in zip(self.object_names, self.object_ids, strict=True):
            if name in self._fallen or name in self._set_aside:
                continue
            z = self._p.getBasePositionAndOrientation(body, physicsClientId=self.client)[0][2]
            if z < -self.config.fallen_below_m:
                self._fallen.add(name)
                log.warning("%s: object %r fell off the table", self.scene.label, name)

    def settle(self) -> bool:
        """Step until every object on the table is at rest (see WorldConfig); return whether
        it settled before ``settle_max_s``. Objects that fell off the table are ignored."""
        cfg = self.config
        hold = max(1, round(cfg.settle_hold_s / cfg.time_step_s))
        calm = 0
        for _ in range(max(1, round(cfg.settle_max_s / cfg.time_step_s))):
            self.step()
            moving = False
            for name, body in zip(self.object_names, self.object_ids, strict=True):
                if name in self._fallen or name in self._set_aside:
                    continue
                lin, ang = self._p.getBaseVelocity(body, physicsClientId=self.client)
                if (
                    math.hypot(*lin) > cfg.settle_linear_speed
                    or math.hypot(*ang) > cfg.settle_angular_speed
                ):
                    moving = True
                    break
            calm = 0 if moving else calm + 1
            if calm >= hold:
                self._check_fallen()
                return True
            if not moving:
                continue
            self._check_fallen()
        log.warning(
            "%s: objects still moving after %.1f s of settling", self.scene.label, cfg.settle_max_s
        )
        return False

    def objects_top_z(self) -> float:
        """Height of the highest point of any object's bounding box above the table."""
        tops = [self._p.getAABB(b, physicsClientId=self.client)[1][2] for b in self.object_ids]
        return max(tops, default=0.0)

    # -------------------------------------------------------------------------- actions

    @property
    def pusher(self) -> str:
        """``"finger"`` or ``"arm"``."""
        return self.actuator.kind

    def push(
        self,
        push: PushSpec | ObjectPushSpec | PushPlan,
        render_steps: list[int] | tuple[int, ...] = (),
        T_world_cam: np.ndarray | None = None,  # noqa: N803
        *,
        spec: PushSpec | ObjectPushSpec | None = None,
    ) -> PushResult:
        """Execute a push with the scene's pusher, then return out of view and settle.

        ``push``: a scene push (the finger: a ``start`` push; the arm: either kind, planned
        here from the world's state), or, with the arm, a :class:`PushPlan` from
        :meth:`plan_push` or from :class:`~gtsam_ip.robot.push.PushPlanner` fed by anything
        else (``spec``, when given, sets the nominal time of a refused plan). After each step
        of the straight-line motion listed in ``render_steps`` (see
        :func:`push_render_steps`) a frame is rendered from ``T_world_cam`` (default: the
        scene's camera) with the pusher in view. A push that cannot start (the finger's
        start inside an object) or that the planner refuses does not move anything
        (``completed`` False, ``reason`` says why).
        """
        from gtsam_ip.robot.push import PushPlan

        if isinstance(push, PushPlan):
            if not isinstance(self.actuator, FetchArm):
                raise ConfigError(f"{self.scene.label}: a planned push needs pusher: arm")
            nominal = spec or ObjectPushSpec("", max(push.distance_m, 1e-3), speed=push.speed_mps)
            return self.actuator.push(nominal, render_steps, T_world_cam, plan=push)
        return self.actuator.push(push, render_steps, T_world_cam)

    def plan_push(self, push: PushSpec | ObjectPushSpec) -> PushPlan:
        """The arm's plan for a scene push from the current state (nothing moves); planned
        angles draw from the world's push generator."""
        if not isinstance(self.actuator, FetchArm):
            raise ConfigError(f"{self.scene.label}: planning a push needs pusher: arm")
        return self.actuator.plan(push, self.push_rng)

    def move_arm(self, q: np.ndarray) -> float:
        """Drive the arm to the full joint configuration ``q`` (model joint order) along a
        timed joint-space line; return the simulated time it took."""
        return self.actuator.move(q)

    def tuck(self) -> float:
        """Bring the arm back to its rest (tuck) pose through the untucked pose; return the
        simulated time."""
        if not isinstance(self.actuator, FetchArm):
            raise ConfigError(f"{self.scene.label}: the finger has no tuck pose")
        arm = self.actuator
        return arm.move(arm.planner.q_untucked(arm.q())) + arm.move(arm.q_rest)

    def set_gripper(self, opening_m: float) -> float:
        """Open (each finger ``opening_m`` from the centre, at most 0.05) or close (0) the
        gripper under ``WorldConfig.gripper_force_n``; return the opening reached."""
        return self.actuator.set_gripper(opening_m)

    def grasp(self, T_world_gripper: np.ndarray, **kwargs) -> GraspResult:  # noqa: N803
        """Grasp at ``T_world_gripper`` (gripper_link's pose; its x axis the approach): open,
        come in from ``approach_m`` back along x, close under the force limit, lift
        ``lift_m``. The arm stays there holding; :meth:`set_gripper` releases."""
        return self.actuator.grasp(np.asarray(T_world_gripper, dtype=np.float64), **kwargs)

    def execute_grasp(self, plan, hold_s: float = 0.0) -> GraspResult:
        """Execute a :class:`~gtsam_ip.robot.push.GraspPlan` made by anything (open, approach,
        reach, close, lift, hold ``hold_s``); the arm stays there holding."""
        if not isinstance(self.actuator, FetchArm):
            raise ConfigError(f"{self.scene.label}: a planned grasp needs the Fetch's arm")
        return self.actuator.execute_grasp(plan, hold_s)

    def undo_grasp(self, plan) -> float:
        """After :meth:`execute_grasp`: put down what the hand still holds, open, and go
        back to the rest pose the way the plan came; return the simulated time."""
        if not isinstance(self.actuator, FetchArm):
            raise ConfigError(f"{self.scene.label}: a planned grasp needs the Fetch's arm")
        return self.actuator.undo_grasp(plan)

    def take_away_held(self) -> list[str]:
        """Set aside (:meth:`set_aside`) whatever the gripper's fingers hold; the names."""
        held = self.objects_between_fingers()
        for name in held:
            self.set_aside(name)
        return held

    def set_aside(self, name: str) -> None:
        """Take an object off the table and out of every view (what a robot does with an
        object it has grasped): it is moved far below the floor and frozen there; it keeps
        its index, and settling ignores it."""
        p, c = self._p, self.client
        index = self.scene.object_index(name)
        body = self.object_ids[index]
        far = [0.0, 50.0 + 2.0 * index, -100.0]
        p.resetBasePositionAndOrientation(body, far, [0, 0, 0, 1], physicsClientId=c)
        p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=c)
        p.changeDynamics(body, -1, mass=0.0, physicsClientId=c)
        self._set_aside.add(name)

    @property
    def set_aside_objects(self) -> frozenset[str]:
        return frozenset(self._set_aside)

    @property
    def fallen_objects(self) -> frozenset[str]:
        """The objects found off the table (below it by ``fallen_below_m``) when the scene
        settled: pushed or knocked over its edge."""
        return frozenset(self._fallen)

    def joint_positions(self) -> dict[str, float]:
        """The robot's joint positions (empty with the finger)."""
        return self.actuator.joint_positions()

    # ------------------------------------------------------------------- the robot's head

    def _init_head(self, robot_config: RobotConfig | None) -> None:
        """The head chain's commanded positions (robot scenes) and the limits of its moves."""
        from gtsam_ip.robot.config import DEFAULT_ROBOT_CONFIG

        robot = self.scene.robot
        self._head_motion = (robot_config or DEFAULT_ROBOT_CONFIG).motion
        self._q_head = None if robot is None else np.array(robot.joint_positions, np.float64)
        self._T_world_base = None if robot is None else robot.T_world_base(self.scene.table.height)

    def head_joint_positions(self) -> dict[str, float]:
        """The head chain's joints as measured (torso lift in m, head pan and tilt in rad; by
        name, :data:`~gtsam_ip.sim.scene.ROBOT_JOINT_NAMES`): the simulated Fetch's encoders
        with ``pusher: arm``, the kinematic state of the camera mount with the finger. Empty
        without ``robot``."""
        if isinstance(self.actuator, FetchArm):
            q = self.actuator.joint_positions()
            return {name: q[name] for name in ROBOT_JOINT_NAMES}
        if self._q_head is None:
            return {}
        return dict(zip(ROBOT_JOINT_NAMES, (float(v) for v in self._q_head), strict=True))

    def T_base_cam(self) -> np.ndarray:  # noqa: N802
        """``base_link`` -> the head camera's optical frame now: Pinocchio forward kinematics
        of the head chain at the measured joints (robot scenes)."""
        if self._q_head is None:
            raise ConfigError(f"{self.scene.label}: the scene has no robot (give robot)")
        q = self.head_joint_positions()
        return head.T_base_cam_at(np.array([q[n] for n in ROBOT_JOINT_NAMES]))

    def T_world_cam(self) -> np.ndarray:  # noqa: N802
        """The camera's pose now: the robot's head camera (:meth:`T_base_cam` on the base),
        or the scene's fixed camera (a trajectory scene: its first pose)."""
        if self._T_world_base is None:
            return self.scene.T_world_cam()
        return self._T_world_base @ self.T_base_cam()

    def move_head(
        self,
        *,
        torso_lift: float | None = None,
        head_pan: float | None = None,
        head_tilt: float | None = None,
        velocity_scale: float = 1.0,
        render_steps: list[int] | tuple[int, ...] = (),
    ) -> HeadMoveResult:
        """Move the robot's head chain: the joints given go to these positions (m, rad) along
        one synchronised joint-space line timed within the URDF's velocity limits (times
        ``velocity_scale``) and the acceleration limits of ``RobotConfig.motion``
        (:mod:`gtsam_ip.sim.head`), then the scene settles. With ``pusher: arm`` the Fetch's
        joints follow it under position control (the arm holds its command; the rest pose and
        the push planner take the new head); with the finger the camera mount follows it
        exactly. After each step of the move listed in ``render_steps`` (see
        :func:`gtsam_ip.sim.head.head_render_steps`) a frame is rendered from the head camera
        of that moment. Later frames (``render()`` without a pose) come from the new head."""
        spec = HeadMoveSpec(torso_lift, head_pan, head_tilt, velocity_scale)
        if self._q_head is None:
            raise ConfigError(f"{self.scene.label}: moving the head needs the robot (give robot)")
        head.check_head_move(spec)
        t0 = self.sim_time_s
        trajectory = self.head_move_trajectory(spec)
        target = trajectory.end.copy()
        render = set(render_steps)
        if isinstance(self.actuator, FetchArm):
            frames = self.actuator.follow_head(trajectory, render)
        else:
            frames = []
            for k in range(1, head.head_move_steps(trajectory, self.config.time_step_s) + 1):
                self._q_head = trajectory.sample(k * self.config.time_step_s)[0]
                self.step()
                if k in render:
                    frames.append(self.render())
        self._q_head = target
        self.settle()
        commanded = dict(zip(ROBOT_JOINT_NAMES, (float(v) for v in target), strict=True))
        return HeadMoveResult(frames, self.sim_time_s - t0, commanded, self.head_joint_positions())

    def head_move_trajectory(self, spec: HeadMoveSpec):
        """The timed move ``spec`` would make from the head's commanded positions now
        (nothing moves): a :class:`~gtsam_ip.robot.trajectory.JointTrajectory` over
        :data:`~gtsam_ip.sim.scene.ROBOT_JOINT_NAMES`, for example to choose
        ``render_steps`` with :func:`gtsam_ip.sim.head.head_render_steps`."""
        if self._q_head is None:
            raise ConfigError(f"{self.scene.label}: moving the head needs the robot (give robot)")
        target = head.head_targets(spec, self._q_head)
        return head.head_trajectory(self._q_head, target, self._head_motion, spec.velocity_scale)

    def run_step(
        self, step: ScriptStep, render_steps: list[int] | tuple[int, ...] = ()
    ) -> PushResult | HeadMoveResult:
        """One step of a scene's script: a push (:meth:`push`) or a head move
        (:meth:`move_head`)."""
        if isinstance(step, HeadMoveSpec):
            return self.move_head(
                torso_lift=step.torso_lift,
                head_pan=step.head_pan,
                head_tilt=step.head_tilt,
                velocity_scale=step.velocity_scale,
                render_steps=render_steps,
            )
        return self.push(step, render_steps)

    def _head_truth(self, truth: FrameGroundTruth) -> None:
        """The camera mount's joints and link tree in a frame's ground truth (robot scenes
        with the finger, where the Fetch is not simulated): what /joint_states and /tf carry."""
        if self._q_head is None:
            return
        truth.joint_positions = self.head_joint_positions()
        truth.link_transforms = head.head_link_transforms(self._q_head)

    # ----------------------------------------------------------------------- ground truth

    @property
    def object_names(self) -> list[str]:
        return [o.name for o in self.scene.objects]

    def object_pose(self, name: str) -> np.ndarray:
        """T_world_obj of an object (its mesh frame in the table frame)."""
        body = self.object_ids[self.scene.object_index(name)]
        xyz, quat = self._p.getBasePositionAndOrientation(body, physicsClientId=self.client)
        return T_from_xyz_quat(np.array(xyz), np.array(quat))

    def object_poses(self) -> dict[str, np.ndarray]:
        """T_world_obj of every object, by name."""
        return {name: self.object_pose(name) for name in self.object_names}

    def objects(self) -> list[ObjectInfo]:
        """Ground-truth records: index (= instance-mask value), name, shape, mesh (object
        frame; the rendered visual mesh, welded)."""
        out = []
        for i, (obj, geometry) in enumerate(zip(self.scene.objects, self.geometries, strict=True)):
            vertices, triangles = geometry.visual.welded()
            out.append(ObjectInfo(obj.name, i, obj.shape_dict(), vertices, triangles))
        return out

    def object_distance(self, name_a: str, name_b: str, max_m: float = 1.0) -> float:
        """Closest distance (m) between two objects' collision shapes; negative when they
        penetrate, ``max_m`` when farther apart than that."""
        a = self.object_ids[self.scene.object_index(name_a)]
        b = self.object_ids[self.scene.object_index(name_b)]
        pts = self._p.getClosestPoints(a, b, max_m, physicsClientId=self.client)
        return min((pt[8] for pt in pts), default=max_m)

    def object_box(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """``(T_world_box, size)``: the object's bounding box (of its visual mesh, in its own
        frame) posed in the world."""
        index = self.scene.object_index(name)
        vertices = self.geometries[index].visual.vertices
        lo, hi = vertices.min(axis=0), vertices.max(axis=0)
        T_obj_box = np.eye(4)
        T_obj_box[:3, 3] = (lo + hi) / 2
        return self.object_pose(name) @ T_obj_box, hi - lo

    def objects_between_fingers(self) -> list[str]:
        """The objects touching both gripper fingers (the Fetch; empty with the finger)."""
        if not isinstance(self.actuator, FetchArm):
            return []
        p, c = self._p, self.client
        fingers = self.actuator.finger_links()
        out = []
        for name, body in zip(self.object_names, self.object_ids, strict=True):
            touching = [
                bool(p.getContactPoints(self.actuator.body, body, link, -1, physicsClientId=c))
                for link in fingers
            ]
            if all(touching):
                out.append(name)
        return out

    def finger_position(self) -> np.ndarray:
        """Where the finger is (finger scenes)."""
        if not isinstance(self.actuator, Finger):
            raise ConfigError(f"{self.scene.label}: the pusher is the arm, not the finger")
        return self.actuator.position()

    # --------------------------------------------------------------------------- rendering

    def render(
        self,
        T_world_cam: np.ndarray | None = None,
        index: int = 0,  # noqa: N803
        timestamp_ns: int | None = None,
        ground_truth: bool = True,
    ) -> RGBDFrame:
        """Render the camera at ``T_world_cam`` (default: the scene's camera).

        Returns the frame with noise applied (when the world has a noise model) and its
        ground truth: the camera pose, every object's pose, the instance mask (object index
        per pixel; -1 for table, room, finger and background, :data:`ROBOT_MASK_VALUE` (65534)
        for the Fetch) and, with the Fetch, its joint positions and link transforms.
        ``timestamp_ns`` defaults to the simulated time. ``ground_truth`` False renders the
        sensor's view alone (``frame.ground_truth`` None; no ground-truth query is made).
        """
        T = self.T_world_cam() if T_world_cam is None else np.asarray(T_world_cam, float)
        cfg = self.config
        intr = self.scene.intrinsics
        with camera.suppress_c_stdout():
            image = camera.render(self.client, T, intr, cfg.near_m, cfg.far_m, self.renderer)
        mask = self._mask_lut[np.clip(image.body_ids + 1, 0, len(self._mask_lut) - 1)]
        depth, rgb = image.depth, image.rgb
        if self.noise_config.enabled:
            depth = self._noise.apply_depth(depth, self._rng)
            rgb = self._noise.apply_rgb(rgb, self._rng)
        if timestamp_ns is None:
            timestamp_ns = round(self.sim_time_s * 1e9)
        truth = None
        if ground_truth:
            truth = FrameGroundTruth(
                T_world_cam=T.copy(), T_world_obj=self.object_poses(), instance_mask=mask
            )
        if truth is not None and isinstance(self.actuator, FetchArm):
            truth.joint_positions = self.actuator.joint_positions()
            truth.link_transforms = self.actuator.link_transforms()
        elif truth is not None:
            self._head_truth(truth)
        return RGBDFrame(
            rgb=rgb,
            depth=depth,
            intrinsics=intr,
            timestamp_ns=int(timestamp_ns),
            index=index,
            frame_id=DEFAULT_FRAME_ID,
            ground_truth=truth,
        )

    def describe_noise(self) -> dict:
        return self._noise.describe()

    # ----------------------------------------------------------------------------- closing

    def close(self) -> None:
        """Disconnect the pybullet client and delete the temporary files (idempotent)."""
        self._finalizer()
        self.client = -1

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ------------------------------------------------------------------------------- helpers


def _release(p, client: int, tmp: tempfile.TemporaryDirectory) -> None:
    with _EGL_LOCK:
        _EGL_CLIENTS.discard(client)
    try:
        with camera.suppress_c_stdout():  # the EGL plugin prints on unloading
            p.disconnect(physicsClientId=client)
    except p.error:  # already disconnected
        pass
    tmp.cleanup()


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name)[:40]


def _collision_shape(p, client: int, geometry: meshes.ObjectGeometry, path: Path) -> int:
    """The collision shape of an object; a mesh is written to ``path`` first. pybullet makes
    one convex hull per OBJ object (part), so a convex decomposition stays a compound."""
    if geometry.collision == "box":
        return p.createCollisionShape(
            p.GEOM_BOX, halfExtents=list(geometry.half_extents or ()), physicsClientId=client
        )
    if geometry.collision == "cylinder":
        return p.createCollisionShape(
            p.GEOM_CYLINDER, radius=geometry.radius, height=geometry.height, physicsClientId=client
        )
    if geometry.collision == "sphere":
        return p.createCollisionShape(p.GEOM_SPHERE, radius=geometry.radius, physicsClientId=client)
    assert geometry.collision_mesh is not None
    meshes.write_obj(geometry.collision_mesh, path)
    return p.createCollisionShape(p.GEOM_MESH, fileName=str(path), physicsClientId=client)


def _raise_on_overlaps(p, client: int, scene: Scene, bodies: list[int], tolerance: float) -> None:
    """SceneError naming both objects when two penetrate by more than ``tolerance``."""
    for i in range(len(bodies)):
        for j in range(i + 1, len(bodies)):
            pts = p.getClosestPoints(bodies[i], bodies[j], 0.0, physicsClientId=client)
            depth = -min((pt[8] for pt in pts), default=0.0)
            if depth > tolerance:
                a, b = scene.objects[i].name, scene.objects[j].name
                raise SceneError(
                    scene.label,
                    f"objects[{i}] ({a}) and objects[{j}] ({b}) overlap by {depth * 1000:.1f} mm "
                    f"at the start (more than {tolerance * 1000:.1f} mm); move them apart",
                )


def check_overlaps(scene: Scene, config: WorldConfig | None = None) -> None:
    """Raise SceneError when two objects of ``scene`` overlap at their initial poses (physics
    only: no renderer, no textures)."""
    p = camera.import_pybullet()

    config = config or WorldConfig()
    with tempfile.TemporaryDirectory(prefix="gtsam_ip_check_") as tmp:
        with camera.suppress_c_stdout():
            client = p.connect(p.DIRECT)
        try:
            bodies = []
            for i, obj in enumerate(scene.objects):
                geometry = meshes.object_geometry(obj, scene.base_dir, config.texture_px_per_m)
                col = _collision_shape(p, client, geometry, Path(tmp) / f"c{i}.obj")
                xyz, quat = T_to_xyz_quat(meshes.initial_pose(obj, geometry))
                bodies.append(
                    p.createMultiBody(
                        0.0, col, -1, xyz.tolist(), quat.tolist(), physicsClientId=client
                    )
                )
            _raise_on_overlaps(p, client, scene, bodies, config.overlap_tolerance_m)
        finally:
            p.disconnect(physicsClientId=client)
