"""TUM RGB-D benchmark folders: reader and writer.

Layout (docs/formats-folders.md): ``rgb.txt`` and ``depth.txt`` list ``timestamp filename``
lines, ``rgb/*.png`` hold 8-bit colour, ``depth/*.png`` 16-bit depth at 5000 units per metre
(0 = invalid), the optional ``groundtruth.txt`` holds ``timestamp tx ty tz qx qy qz qw`` lines
of T_world_cam. This project adds ``camera.json`` (intrinsics, frame id) and a
``ground_truth/`` folder (scene document, meshes, per-object trajectories of T_world_obj,
instance masks).

Timestamps and trajectory files are handled by gtsam_ip.io.tum_trajectory (exact integer
ns), image files by gtsam_ip.io.images.
"""

from __future__ import annotations

import json
import logging
import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from gtsam_ip.errors import FormatError, InputError, OutputError
from gtsam_ip.io.atomic import atomic_output
from gtsam_ip.io.cameras import guess_tum_camera
from gtsam_ip.io.images import (
    check_image_size,
    depth_to_raw,
    read_depth_image,
    read_instance_mask,
    read_rgb_image,
)
from gtsam_ip.io.intrinsics_file import (
    load_intrinsics,
    read_json_object,
)
from gtsam_ip.io.source import (
    DEPTH_SCALE_RANGE,
    ReadOptions,
    SequenceSource,
    SequenceWriter,
    WriteOptions,
    given_intrinsics,
    with_distortion_option,
)
from gtsam_ip.io.tum_trajectory import (
    NS_PER_S,
    associate,
    format_timestamp,
    interpolate_poses,
    read_stamped_rows,
    read_tum_trajectory_ns,
    trajectory_text,
)
from gtsam_ip.types import (
    DEFAULT_FRAME_ID,
    FrameGroundTruth,
    Intrinsics,
    ObjectInfo,
    RGBDFrame,
    SequenceGroundTruth,
    stamp_offset_summary,
)

log = logging.getLogger(__name__)

#: Raw depth units per metre of TUM depth images.
TUM_DEPTH_SCALE = 5000.0
#: Files in the folder that may hold the intrinsics, in order of preference.
CAMERA_FILES = ("camera.json", "intrinsics.json")
GROUND_TRUTH_DIR = "ground_truth"
_OBJECT_NAME = re.compile(r"\w[\w.+-]*")


# --------------------------------------------------------------------------- writer files


def _list_text(title: str, rows: Iterable[tuple[str, str]]) -> str:
    head = f"# {title}\n# file: written by gtsam-ip\n# timestamp filename\n"
    return head + "".join(f"{stamp} {name}\n" for stamp, name in rows)


def _imwrite(path: Path, image: np.ndarray) -> None:
    import cv2

    if not cv2.imwrite(str(path), image):
        raise OutputError(f"{path}: cannot write the image")


# --------------------------------------------------------------------------- meshes


def _write_mesh(path: Path, vertices: np.ndarray, triangles: np.ndarray) -> None:
    import open3d as o3d  # slow to import: only when there are meshes

    mesh = o3d.geometry.TriangleMesh()
    mesh.vertices = o3d.utility.Vector3dVector(np.asarray(vertices, dtype=np.float64))
    mesh.triangles = o3d.utility.Vector3iVector(np.asarray(triangles, dtype=np.int32))
    if not o3d.io.write_triangle_mesh(str(path), mesh):
        raise OutputError(f"{path}: cannot write the mesh")


def _read_mesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    import open3d as o3d

    if not path.is_file():
        raise InputError(path, "no such mesh file")
    mesh = o3d.io.read_triangle_mesh(str(path))
    vertices = np.asarray(mesh.vertices, dtype=np.float64).reshape(-1, 3)
    triangles = np.asarray(mesh.triangles, dtype=np.int64).reshape(-1, 3)
    if len(vertices) == 0:
        raise FormatError(path, "cannot read a triangle mesh (empty or not a PLY mesh)")
    return vertices, triangles


# --------------------------------------------------------------------------- reader


def _resolve_intrinsics(folder: Path, options: ReadOptions) -> tuple[Intrinsics, str]:
    """Intrinsics from the options, else the folder's camera file; and where they came from.

    ``options.distortion`` replaces the distortion of either."""
    given = given_intrinsics(options)
    if given is None:
        for name in CAMERA_FILES:
            if (folder / name).is_file():
                given = load_intrinsics(folder / name), name
                break
    if given is None:
        raise InputError(folder, _no_intrinsics_message(folder))
    return with_distortion_option(given[0], options), given[1]


def _no_intrinsics_message(folder: Path) -> str:
    """How to give the intrinsics, naming the benchmark's camera the folder points to."""
    hint = guess_tum_camera(folder.resolve().name)
    try:  # the benchmark's lists name their bag: "# file: 'rgbd_dataset_freiburg1_rpy.bag'"
        head = (folder / "rgb.txt").read_text(errors="replace")[:500]
        hint = hint or guess_tum_camera(" ".join(ln for ln in head.splitlines() if "#" in ln))
    except OSError:
        pass
    seen = f" (this looks like freiburg{hint[-1]}: --camera {hint})" if hint else ""
    return (
        "no camera intrinsics: for the TUM benchmark's sequences give the published camera "
        f"model with --camera tum-fr1, tum-fr2 or tum-fr3{seen}; otherwise --intrinsics FX FY "
        "CX CY W H (with --distortion K1 K2 P1 P2 K3 if the images are not undistorted), "
        "--intrinsics-file JSON, or a camera.json in the folder"
    )


class TumSource(SequenceSource):
    """A TUM RGB-D folder; frames are the rgb/depth pairs, in rgb timestamp order.

    ``timestamp_ns`` of a frame is its rgb timestamp. Ground truth per frame (when any
    is present): T_world_cam from ``groundtruth.txt``, T_world_obj from
    ``ground_truth/objects/<name>.tum``, both interpolated within
    ``ReadOptions.sync_tolerance_s``; instance masks from ``ground_truth/instance_mask.txt``.
    """

    format_name = "tum"

    def __init__(self, path: str | Path, options: ReadOptions | None = None):
        super().__init__(Path(path))
        options = options or ReadOptions()  # its values are checked when it is made
        folder = self.path
        if not folder.is_dir():
            raise InputError(folder, "no such folder" if not folder.exists() else "not a folder")
        rgb_rows = read_stamped_rows(folder / "rgb.txt", 2, "timestamp filename")
        depth_rows = read_stamped_rows(folder / "depth.txt", 2, "timestamp filename")
        tolerance_ns = int(round(options.sync_tolerance_s * NS_PER_S))
        pairs = associate(
            [r.stamp_ns for r in rgb_rows], [r.stamp_ns for r in depth_rows], tolerance_ns
        )
        if not pairs:
            raise FormatError(
                folder,
                f"no rgb/depth pairs within {options.sync_tolerance_s} s "
                f"({len(rgb_rows)} rgb, {len(depth_rows)} depth entries)",
            )
        if len(pairs) < len(rgb_rows):
            log.info(
                "%s: %d of %d rgb images have no depth within %g s",
                folder,
                len(rgb_rows) - len(pairs),
                len(rgb_rows),
                options.sync_tolerance_s,
            )
        # The drop account: every listed image without a partner.
        self._frames_listed = max(len(rgb_rows), len(depth_rows))
        self._drop_tolerance_s = options.sync_tolerance_s
        paired_rgb, paired_depth = {i for i, _ in pairs}, {j for _, j in pairs}
        for listing, rows, paired, reason in (
            ("rgb.txt", rgb_rows, paired_rgb, "rgb_unpaired"),
            ("depth.txt", depth_rows, paired_depth, "depth_unpaired"),
        ):
            for k, row in enumerate(rows):
                if k not in paired:
                    self._drop(reason, row.stamp_ns, f"{listing} line {row.line}")
        self._rgb_files = [folder / rgb_rows[i].fields[1] for i, _ in pairs]
        self._depth_files = [folder / depth_rows[j].fields[1] for _, j in pairs]
        self._stamps_ns = [rgb_rows[i].stamp_ns for i, _ in pairs]
        self._depth_stamps_ns = [depth_rows[j].stamp_ns for _, j in pairs]
        self._depth_offsets_ns = np.array(
            [depth_rows[j].stamp_ns - rgb_rows[i].stamp_ns for i, j in pairs], dtype=np.int64
        )
        for listing, files in (("rgb.txt", self._rgb_files), ("depth.txt", self._depth_files)):
            missing = [f for f in files if not f.is_file()]
            if missing:
                raise InputError(
                    missing[0], f"no such image file (listed in {listing}; {len(missing)} missing)"
                )

        camera_doc = self._camera_document(folder)
        self._intrinsics, self._intrinsics_from = _resolve_intrinsics(folder, options)
        self._frame_id = str(camera_doc.get("frame_id", DEFAULT_FRAME_ID))
        self._depth_scale = float(
            options.depth_scale or camera_doc.get("depth_scale") or TUM_DEPTH_SCALE
        )
        self._tolerance_ns = tolerance_ns
        self._load_frame_ground_truth(folder)
        # The scene document is checked now; its meshes are read (open3d) on first use.
        self._scene, self._mesh_files = _read_scene(folder / GROUND_TRUTH_DIR)
        self._n_rgb, self._n_depth = len(rgb_rows), len(depth_rows)
        self[0]  # fail early on a first frame that cannot be decoded or does not fit

    @staticmethod
    def _camera_document(folder: Path) -> dict[str, Any]:
        for name in CAMERA_FILES:
            if (folder / name).is_file():
                doc = read_json_object(folder / name)
                if "depth_scale" in doc:
                    scale = doc["depth_scale"]
                    lo, hi = DEPTH_SCALE_RANGE
                    number = isinstance(scale, int | float) and not isinstance(scale, bool)
                    if not number or not lo <= scale <= hi:  # NaN fails the comparisons
                        raise InputError(
                            folder / name,
                            f"bad depth_scale {scale!r} (units per metre, {lo:g} to {hi:g})",
                        )
                return doc
        return {}

    def _load_frame_ground_truth(self, folder: Path) -> None:
        stamps = self._stamps_ns
        n = len(stamps)
        self._T_world_cam: list[np.ndarray | None] = [None] * n
        self._T_world_obj: list[dict[str, np.ndarray]] = [{} for _ in range(n)]
        self._mask_files: list[Path | None] = [None] * n
        self._has_frame_gt = False
        gt_file = folder / "groundtruth.txt"
        if gt_file.is_file():
            sample_ns, poses = read_tum_trajectory_ns(gt_file)
            self._T_world_cam = interpolate_poses(sample_ns, poses, stamps, self._tolerance_ns)
            self._has_frame_gt = True
        gt_dir = folder / GROUND_TRUTH_DIR
        objects_dir = gt_dir / "objects"
        if objects_dir.is_dir():
            for traj in sorted(objects_dir.glob("*.tum")):
                sample_ns, poses = read_tum_trajectory_ns(traj)
                for k, T in enumerate(
                    interpolate_poses(sample_ns, poses, stamps, self._tolerance_ns)
                ):
                    if T is not None:
                        self._T_world_obj[k][traj.stem] = T
                self._has_frame_gt = True
        mask_list = gt_dir / "instance_mask.txt"
        if mask_list.is_file():
            rows = read_stamped_rows(mask_list, 2, "timestamp filename")
            for k, j in associate(stamps, [r.stamp_ns for r in rows], self._tolerance_ns):
                self._mask_files[k] = gt_dir / rows[j].fields[1]
            self._has_frame_gt = True

    # -- SequenceSource

    def __len__(self) -> int:
        return len(self._stamps_ns)

    @property
    def intrinsics(self) -> Intrinsics:
        return self._intrinsics

    @property
    def timestamps_ns(self) -> list[int]:
        """The frames' (rgb) timestamps in ns."""
        return list(self._stamps_ns)

    @property
    def depth_scale(self) -> float:
        return self._depth_scale

    def rgb_depth_offsets_ns(self) -> np.ndarray:
        return self._depth_offsets_ns.copy()

    def camera_pose_coverage(self) -> int | None:
        if not (self.path / "groundtruth.txt").is_file():
            return None
        return sum(T is not None for T in self._T_world_cam)

    def stamp_ns(self, index: int) -> int:
        return self._stamps_ns[index]

    def _read_frame(self, index: int) -> RGBDFrame:
        rgb_file, depth_file = self._rgb_files[index], self._depth_files[index]
        rgb = read_rgb_image(rgb_file)
        check_image_size(rgb_file, rgb, self._intrinsics)
        depth = read_depth_image(depth_file, self._depth_scale)
        check_image_size(depth_file, depth, self._intrinsics)
        gt = None
        if self._has_frame_gt:
            mask = None
            if self._mask_files[index] is not None:
                mask = read_instance_mask(self._mask_files[index])
                check_image_size(self._mask_files[index], mask, self._intrinsics)
            T = self._T_world_cam[index]
            gt = FrameGroundTruth(
                T_world_cam=None if T is None else T.copy(),
                T_world_obj={k: v.copy() for k, v in self._T_world_obj[index].items()},
                instance_mask=mask,
            )
        return RGBDFrame(
            rgb=rgb,
            depth=depth,
            intrinsics=self._intrinsics,
            timestamp_ns=self._stamps_ns[index],
            index=index,
            frame_id=self._frame_id,
            ground_truth=gt,
            depth_timestamp_ns=self._depth_stamps_ns[index],
        )

    @property
    def ground_truth(self) -> SequenceGroundTruth | None:
        """The scene document and objects (meshes included) of ground_truth/scene.json."""
        if self._scene is not None:
            for obj, mesh_file in zip(self._scene.objects, self._mesh_files, strict=True):
                if mesh_file is not None and obj.mesh_vertices is None:
                    obj.mesh_vertices, obj.mesh_triangles = _read_mesh(mesh_file)
        return self._scene

    def describe(self) -> dict[str, Any]:
        gt_dir = self.path / GROUND_TRUTH_DIR
        return {
            "frames": len(self),
            "rgb_entries": self._n_rgb,
            "depth_entries": self._n_depth,
            "depth_scale": self._depth_scale,
            "intrinsics_from": self._intrinsics_from,
            "frame_id": self._frame_id,
            "groundtruth.txt": (self.path / "groundtruth.txt").is_file(),
            "camera_poses": sum(T is not None for T in self._T_world_cam),
            "scene.json": (gt_dir / "scene.json").is_file(),
            "instance_masks": sum(m is not None for m in self._mask_files),
            "rgb_depth_offset": stamp_offset_summary(self._depth_offsets_ns),
        }


def _read_scene(gt_dir: Path) -> tuple[SequenceGroundTruth | None, list[Path | None]]:
    """The scene document of ``gt_dir/scene.json`` without meshes, and each object's mesh file."""
    scene_file = gt_dir / "scene.json"
    if not scene_file.is_file():
        return None, []
    doc = read_json_object(scene_file)
    entries = doc.pop("objects", [])
    if not isinstance(entries, list):
        raise FormatError(scene_file, "'objects' must be a list")
    objects, mesh_files = [], []
    for k, entry in enumerate(entries):
        if not isinstance(entry, dict) or "name" not in entry or "index" not in entry:
            raise FormatError(scene_file, f"objects[{k}] needs a name and an index")
        entry = dict(entry)
        mesh_file = entry.pop("mesh_file", None)
        if mesh_file is not None:  # the file wins over an inline mesh
            entry.pop("mesh", None)
        try:
            objects.append(ObjectInfo.from_dict(entry))
        except (TypeError, ValueError, AttributeError, KeyError, OverflowError) as exc:
            raise FormatError(scene_file, f"objects[{k}]: malformed ({exc})") from None
        if mesh_file is not None:
            if not (gt_dir / str(mesh_file)).is_file():
                raise InputError(gt_dir / str(mesh_file), f"no such mesh file (objects[{k}])")
            mesh_file = gt_dir / str(mesh_file)
        mesh_files.append(mesh_file)
    return SequenceGroundTruth(objects=objects, scene=doc), mesh_files


# --------------------------------------------------------------------------- writer


def _check_object_name(path: Path, name: str) -> str:
    if not isinstance(name, str) or not _OBJECT_NAME.fullmatch(name):
        raise FormatError(
            path, f"object name {name!r} cannot be a file name (letters, digits, _.+-)"
        )
    return name


class TumWriter(SequenceWriter):
    """Writes a TUM RGB-D folder (with camera.json and ground_truth/), streaming the frames.

    Depth is stored as ``round(z * 5000)`` in 16-bit PNGs (NaN, <= 0 or beyond 13.107 m
    become 0 = invalid). Image files are named by the timestamp with 6 decimals as TUM
    does; the lists hold the exact timestamp (9 decimals when it is not whole microseconds).
    """

    format_name = "tum"

    def write(
        self,
        path: Path,
        frames: Iterable[RGBDFrame],
        ground_truth: SequenceGroundTruth | None = None,
        options: WriteOptions | None = None,
    ) -> int:
        path = Path(path)
        overwrite = (options or WriteOptions()).overwrite
        with atomic_output(path, overwrite=overwrite) as tmp:
            count = _write_folder(tmp, path, frames, ground_truth)
        log.info("%s: wrote %d frames", path, count)
        return count


def _write_folder(
    tmp: Path, dst: Path, frames: Iterable[RGBDFrame], ground_truth: SequenceGroundTruth | None
) -> int:
    import cv2

    for sub in ("", "rgb", "depth"):
        (tmp / sub).mkdir()
    gt_dir = tmp / GROUND_TRUTH_DIR
    rgb_rows: list[tuple[str, str]] = []
    depth_rows: list[tuple[str, str]] = []
    depth_names: set[str] = set()
    mask_rows: list[tuple[str, str]] = []
    cam_stamps: list[int] = []
    cam_poses: list[np.ndarray] = []
    obj_tracks: dict[str, tuple[list[int], list[np.ndarray]]] = {}
    intrinsics: Intrinsics | None = None
    frame_id = DEFAULT_FRAME_ID
    previous_ns: int | None = None
    count = 0
    for frame in frames:
        where = f"frame {frame.index} ({format_timestamp(frame.timestamp_ns)} s)"
        if intrinsics is None:
            intrinsics, frame_id = frame.intrinsics, frame.frame_id
        elif frame.intrinsics != intrinsics:
            raise FormatError(dst, f"{where}: intrinsics differ from the first frame's")
        stamp = int(frame.timestamp_ns)
        if stamp < 0 or (previous_ns is not None and stamp <= previous_ns):
            raise FormatError(dst, f"{where}: timestamps must be non-negative and increasing")
        shape = (intrinsics.height, intrinsics.width)
        rgb = np.asarray(frame.rgb)
        if rgb.shape != (*shape, 3) or rgb.dtype != np.uint8:
            raise FormatError(dst, f"{where}: rgb must be {shape[1]}x{shape[0]}x3 uint8")
        if np.shape(frame.depth) != shape:
            raise FormatError(dst, f"{where}: depth must be {shape[1]}x{shape[0]}")
        name = f"{stamp // NS_PER_S}.{stamp % NS_PER_S // 1000:06d}.png"
        if rgb_rows and rgb_rows[-1][1] == f"rgb/{name}":
            raise FormatError(dst, f"{where}: less than 1 us after the previous frame")
        text_stamp = format_timestamp(stamp, 6)
        # Depth at its own stamp when it was taken apart from the colour (a real camera's).
        depth_stamp = stamp + int(frame.depth_offset_ns)
        if depth_stamp < 0:
            raise FormatError(dst, f"{where}: the depth timestamp is negative")
        depth_name = f"{depth_stamp // NS_PER_S}.{depth_stamp % NS_PER_S // 1000:06d}.png"
        if depth_name in depth_names:
            raise FormatError(dst, f"{where}: depth less than 1 us after another frame's depth")
        depth_names.add(depth_name)
        _imwrite(tmp / "rgb" / name, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        _imwrite(tmp / "depth" / depth_name, depth_to_raw(frame.depth, TUM_DEPTH_SCALE))
        rgb_rows.append((text_stamp, f"rgb/{name}"))
        depth_rows.append((format_timestamp(depth_stamp, 6), f"depth/{depth_name}"))
        gt = frame.ground_truth
        if gt is not None:
            if gt.T_world_cam is not None:
                cam_stamps.append(stamp)
                cam_poses.append(np.asarray(gt.T_world_cam, dtype=float))
            for obj_name, T in gt.T_world_obj.items():
                track = obj_tracks.setdefault(_check_object_name(dst, obj_name), ([], []))
                track[0].append(stamp)
                track[1].append(np.asarray(T, dtype=float))
            if gt.instance_mask is not None:
                mask = np.asarray(gt.instance_mask)
                if mask.shape != shape or not np.issubdtype(mask.dtype, np.integer):
                    raise FormatError(
                        dst, f"{where}: instance mask must be {shape[1]}x{shape[0]} integers"
                    )
                if mask.size and (mask.min() < -1 or mask.max() > 65534):
                    raise FormatError(dst, f"{where}: instance mask values outside -1..65534")
                (gt_dir / "instance_mask").mkdir(parents=True, exist_ok=True)
                _imwrite(gt_dir / "instance_mask" / name, (mask + 1).astype(np.uint16))
                mask_rows.append((text_stamp, f"instance_mask/{name}"))
        previous_ns = stamp
        count += 1
    if intrinsics is None:
        raise OutputError(f"{dst}: no frames to write")

    (tmp / "rgb.txt").write_text(_list_text("color images", rgb_rows))
    (tmp / "depth.txt").write_text(_list_text("depth maps", depth_rows))
    camera = {**intrinsics.to_dict(), "frame_id": frame_id, "depth_scale": TUM_DEPTH_SCALE}
    (tmp / "camera.json").write_text(json.dumps(camera, indent=2) + "\n")
    if cam_poses:
        text = trajectory_text(cam_stamps, cam_poses, dst / "groundtruth.txt")
        (tmp / "groundtruth.txt").write_text("# ground truth trajectory (T_world_cam)\n" + text)
    if mask_rows:
        (gt_dir / "instance_mask.txt").write_text(_list_text("instance masks", mask_rows))
    if obj_tracks:
        (gt_dir / "objects").mkdir(parents=True, exist_ok=True)
        for obj_name, (stamps, poses) in obj_tracks.items():
            traj_file = gt_dir / "objects" / f"{obj_name}.tum"
            traj_file.write_text(trajectory_text(stamps, poses, dst / traj_file.relative_to(tmp)))
    if ground_truth is not None:
        _write_scene(gt_dir, dst, ground_truth)
    return count


def _write_scene(gt_dir: Path, dst: Path, ground_truth: SequenceGroundTruth) -> None:
    gt_dir.mkdir(parents=True, exist_ok=True)
    entries = []
    for obj in ground_truth.objects:
        entry = obj.to_dict(with_mesh=False)
        entry["mesh_file"] = None
        if obj.mesh_vertices is not None and obj.mesh_triangles is not None:
            name = _check_object_name(dst, obj.name)
            vertices = np.asarray(obj.mesh_vertices, dtype=np.float64).reshape(-1, 3)
            triangles = np.asarray(obj.mesh_triangles).reshape(-1, 3)
            if triangles.size and (triangles.min() < 0 or triangles.max() >= len(vertices)):
                raise FormatError(dst, f"object {obj.name!r}: mesh triangle index out of range")
            (gt_dir / "meshes").mkdir(exist_ok=True)
            entry["mesh_file"] = f"meshes/{name}.ply"
            _write_mesh(gt_dir / entry["mesh_file"], vertices, triangles)
        entries.append(entry)
    doc = {**ground_truth.scene, "objects": entries}
    try:
        text = json.dumps(doc, indent=2)
    except (TypeError, ValueError) as exc:
        raise FormatError(dst, f"the scene document is not JSON-serialisable ({exc})") from None
    (gt_dir / "scene.json").write_text(text + "\n")
