"""Bags from other cameras, written here with rosbags as their drivers lay them out: the TUM
benchmark's ROS1 bags (OpenNI camera_info, ground truth in /tf as tf/tfMessage), a RealSense
ROS 2 driver, ambiguous and point-cloud-only bags; lens distortion in camera_info."""

from __future__ import annotations

import logging

import numpy as np
import pytest
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from gtsam_ip.errors import FormatError
from gtsam_ip.geometry import T_from_xyz_rpy, T_to_xyz_quat
from gtsam_ip.io.bag_topics import choose_topics
from gtsam_ip.io.cameras import CAMERAS, OPENNI_DEFAULT
from gtsam_ip.io.registry import open_sequence, write_sequence
from gtsam_ip.io.rosbag import BagSource
from gtsam_ip.io.source import ReadOptions
from gtsam_ip.io.tf_tree import TransformTree
from gtsam_ip.types import Intrinsics

from .test_rosbag import DEPTH_TOPIC, INFO_TOPIC, RGB_TOPIC, SMALL, ForeignBag, make_frames

T0_NS = 1_305_031_237_529_735_000
DT_NS = 33_333_333
FR1 = CAMERAS["tum-fr1"].intrinsics
TUM_RGB, TUM_DEPTH = "/camera/rgb/image_color", "/camera/depth/image"
TUM_RGB_INFO, TUM_DEPTH_INFO = "/camera/rgb/camera_info", "/camera/depth/camera_info"
OPTICAL = "/openni_rgb_optical_frame"
#: The Kinect's marker frame to its colour optical frame (a fixed calibration).
T_KINECT_OPTICAL = T_from_xyz_rpy([-0.01, 0.02, 0.05], [-1.5708, 0.0, -1.5708])


def T_world_kinect(t_s: float) -> np.ndarray:  # noqa: N802
    """The motion capture's pose of the Kinect: a slow screw motion."""
    return T_from_xyz_rpy([1.3 + 0.2 * t_s, 0.6 - 0.1 * t_s, 1.5], [0.3 * t_s, 0.1, -0.5 * t_s])


class DriverBag(ForeignBag):
    """ForeignBag plus camera_info with distortion, /tf and point clouds; ROS1 bags use the
    old tf/tfMessage type as the TUM benchmark's bags do."""

    def __init__(self, path, storage):
        super().__init__(path, storage)
        if self.ros1:
            store = get_typestore(Stores.ROS1_NOETIC)
            store.register(
                get_types_from_msg(
                    "geometry_msgs/TransformStamped[] transforms\n", "tf/msg/tfMessage"
                )
            )
            self.store, self.serialize = store, store.serialize_ros1
            self.tf_type = "tf/msg/tfMessage"
        else:
            self.tf_type = "tf2_msgs/msg/TFMessage"

    def info(self, topic, stamp_ns, intr: Intrinsics, d=(0.0,) * 5, model="plumb_bob", frame=""):
        t = self.store.types
        m = {"d": np.asarray(d, float), "k": intr.K.reshape(-1), "r": np.eye(3).reshape(-1)}
        m["p"] = np.hstack([intr.K, np.zeros((3, 1))]).reshape(-1)
        if self.ros1:
            m = {k.upper(): v for k, v in m.items()}
        roi = t["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        msg = t["sensor_msgs/msg/CameraInfo"](
            header=self.header(stamp_ns, frame or "cam_optical"),
            height=intr.height,
            width=intr.width,
            distortion_model=model,
            binning_x=0,
            binning_y=0,
            roi=roi,
            **m,
        )
        self.write(topic, "sensor_msgs/msg/CameraInfo", msg, stamp_ns)

    def frame_image(self, topic, stamp_ns, encoding, pixels, frame_id):
        h, w = pixels.shape[:2]
        rows = np.ascontiguousarray(pixels).reshape(h, -1).view(np.uint8)
        msg = self.store.types["sensor_msgs/msg/Image"](
            header=self.header(stamp_ns, frame_id),
            height=h,
            width=w,
            encoding=encoding,
            is_bigendian=0,
            step=rows.shape[1],
            data=rows.reshape(-1),
        )
        self.write(topic, "sensor_msgs/msg/Image", msg, stamp_ns)

    def tf(self, stamp_ns, transforms, topic="/tf"):
        t = self.store.types
        msgs = []
        for parent, child, T in transforms:
            xyz, q = T_to_xyz_quat(T)
            transform = t["geometry_msgs/msg/Transform"](
                translation=t["geometry_msgs/msg/Vector3"](x=xyz[0], y=xyz[1], z=xyz[2]),
                rotation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
            )
            msgs.append(
                t["geometry_msgs/msg/TransformStamped"](
                    header=self.header(stamp_ns, parent), child_frame_id=child, transform=transform
                )
            )
        self.write(topic, self.tf_type, t[self.tf_type](transforms=msgs), stamp_ns)

    def point_cloud(self, topic, stamp_ns):
        t = self.store.types
        field = t["sensor_msgs/msg/PointField"](name="x", offset=0, datatype=7, count=1)
        msg = t["sensor_msgs/msg/PointCloud2"](
            header=self.header(stamp_ns),
            height=1,
            width=1,
            fields=[field],
            is_bigendian=False,
            point_step=4,
            row_step=4,
            data=np.zeros(4, np.uint8),
            is_dense=True,
        )
        self.write(topic, "sensor_msgs/msg/PointCloud2", msg, stamp_ns)


def _images(h, w, i):
    rng = np.random.default_rng(i)
    rgb = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    depth = np.full((h, w), 1.0 + 0.01 * i, np.float32)
    return rgb, depth


def write_tum_bag(path, n=5, size=(640, 480), depth_delay_ns=10_000_000, tf_start_ns=0):
    """A bag laid out as the TUM benchmark's: OpenNI camera_info, depth 10 ms after colour,
    the motion capture in /tf at 100 Hz (world -> kinect, kinect -> optical frame)."""
    w, h = size
    openni = Intrinsics(525.0, 525.0, 319.5, 239.5, w, h)
    with DriverBag(path, "ros1") as bag:
        for k in range(int(n * DT_NS / 10_000_000) + 3):
            t = T0_NS - 10_000_000 + tf_start_ns + k * 10_000_000
            T = T_world_kinect((t - T0_NS) * 1e-9)  # noqa: N806
            bag.tf(t, [("/world", "/kinect", T), ("/kinect", OPTICAL, T_KINECT_OPTICAL)])
        for i in range(n):
            t = T0_NS + i * DT_NS
            rgb, depth = _images(h, w, i)
            bag.frame_image(TUM_RGB, t, "rgb8", rgb, OPTICAL)
            bag.frame_image(TUM_DEPTH, t + depth_delay_ns, "32FC1", depth, "/openni_depth_frame")
            bag.info(TUM_RGB_INFO, t, openni, frame=OPTICAL)
            bag.info(TUM_DEPTH_INFO, t + depth_delay_ns, openni, frame="/openni_depth_frame")
    return path


# ---------------------------------------------------------------- the TUM benchmark's bags


def test_a_tum_bag_opens_with_its_topics_guessed_and_warns_about_openni_defaults(tmp_path, caplog):
    path = write_tum_bag(tmp_path / "rgbd_dataset_freiburg1_rpy.bag")
    with caplog.at_level(logging.WARNING, logger="gtsam_ip.io.rosbag"):
        with BagSource(path) as src:
            assert len(src) == 5
            facts = src.describe()
            assert src.intrinsics == Intrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)
    warnings = [r.getMessage() for r in caplog.records]
    chosen = next(m for m in warnings if "default (Fetch) topics are absent" in m)
    for topic in (TUM_RGB, TUM_DEPTH, TUM_RGB_INFO):
        assert topic in chosen
    assert any("OpenNI driver's default calibration" in m and "tum-fr1" in m for m in warnings)
    assert facts["guessed_topics"] == {
        "RGB": TUM_RGB,
        "depth": TUM_DEPTH,
        "camera_info": TUM_RGB_INFO,
    }
    offset = facts["rgb_depth_offset"]
    assert offset["median_ms"] == offset["max_abs_ms"] == 10.0 and offset["pairs"] == 5
    # No ground truth unless asked for: /tf may hold anything.
    assert facts["ground_truth_topics"] == []


def test_camera_model_and_distortion_options_override_camera_info(tmp_path, caplog):
    path = write_tum_bag(tmp_path / "tum.bag")
    with caplog.at_level(logging.WARNING, logger="gtsam_ip.io.rosbag"):
        with BagSource(path, ReadOptions(camera="tum-fr1")) as src:
            assert src.intrinsics == FR1 and src[0].intrinsics.distortion == FR1.distortion
            assert src.describe()["camera_info"] == "camera model tum-fr1"
    assert not any("OpenNI" in r.getMessage() for r in caplog.records)
    options = ReadOptions(camera="tum-fr1", distortion=(0.0,) * 5)
    with BagSource(path, options) as src:
        assert src.intrinsics == FR1.pinhole()
    options = ReadOptions(distortion=(0.1, 0.0, 0.0, 0.0, 0.0))  # on camera_info's K
    with BagSource(path, options) as src:
        assert src.intrinsics == OPENNI_DEFAULT.with_distortion((0.1, 0, 0, 0, 0))


def test_ground_truth_from_tf_chains_world_to_the_optical_frame(tmp_path):
    path = write_tum_bag(tmp_path / "tum.bag")
    with BagSource(path, ReadOptions(gt_world_frame="/world")) as src:
        assert src.camera_pose_coverage() == len(src) == 5
        for frame in src:
            want = T_world_kinect((frame.timestamp_ns - T0_NS) * 1e-9) @ T_KINECT_OPTICAL
            # Motion capture at 100 Hz, interpolated at the colour stamp.
            np.testing.assert_allclose(frame.ground_truth.T_world_cam, want, atol=2e-4)
        assert "/tf world -> openni_rgb_optical_frame" in src.describe()["ground_truth_topics"]
    # The marker frame itself, by name (leading slashes do not matter).
    options = ReadOptions(gt_world_frame="world", gt_camera_frame="kinect")
    with BagSource(path, options) as src:
        np.testing.assert_allclose(src[0].ground_truth.T_world_cam, T_world_kinect(0.0), atol=1e-12)
    with pytest.raises(FormatError, match=r"no frame map in /tf \(its frames: kinect, "):
        BagSource(path, ReadOptions(gt_world_frame="map"))


def test_tf_ground_truth_starting_after_the_first_frame_leaves_it_uncovered(tmp_path):
    # /tf starts 50 ms after frame 0 and 16.7 ms after frame 1: within the 20 ms tolerance
    # frame 1 takes the first sample, as the benchmark's tools associate; frame 0 has none.
    path = write_tum_bag(tmp_path / "late.bag", tf_start_ns=60_000_000)
    with BagSource(path, ReadOptions(gt_world_frame="/world")) as src:
        assert src.camera_pose_coverage() == 4
        assert src[0].ground_truth is None
        first = T_world_kinect(0.05) @ T_KINECT_OPTICAL
        np.testing.assert_allclose(src[1].ground_truth.T_world_cam, first, atol=1e-9)


def test_the_tf_tree_interpolates_chains_and_holds_static_edges():
    tree = TransformTree()
    for k in range(11):
        tree.add("/world", "/kinect", k * 10, T_from_xyz_rpy([0.1 * k, 0, 0], [0, 0, 0]), False)
        tree.add("kinect", "optical", k * 10, T_KINECT_OPTICAL, False)  # republished static
    tree.add("kinect", "depth", 0, T_from_xyz_rpy([0, 0.025, 0], [0, 0, 0]), True)
    T = tree.lookup("world", "optical", 55, 20)  # noqa: N806
    np.testing.assert_allclose(T, T_from_xyz_rpy([0.55, 0, 0], [0, 0, 0]) @ T_KINECT_OPTICAL)
    np.testing.assert_allclose(tree.lookup("world", "optical", 1000, 20) is None, True)
    # Between two children of one parent, at any time of the static edge.
    np.testing.assert_allclose(
        tree.lookup("optical", "depth", 30, 20)[:3, 3],
        (np.linalg.inv(T_KINECT_OPTICAL) @ [0, 0.025, 0, 1])[:3],
        atol=1e-12,
    )
    assert tree.lookup("world", "elsewhere", 30, 20) is None


# ---------------------------------------------------------------- other drivers


REALSENSE = "/camera/camera"


def test_a_realsense_ros2_bag_picks_aligned_depth_and_reads_the_distortion(tmp_path):
    d = (0.1, -0.05, 0.001, -0.002, 0.01)
    intr = Intrinsics(61.0, 61.5, 31.0, 23.5, 64, 48)
    path = tmp_path / "realsense.mcap"
    with DriverBag(path, "mcap") as bag:
        for i in range(3):
            t = T0_NS + i * DT_NS
            rgb, depth = _images(48, 64, i)
            mm = np.rint(depth * 1000).astype(np.uint16)
            frame = "camera_color_optical_frame"
            bag.frame_image(f"{REALSENSE}/color/image_raw", t, "rgb8", rgb, frame)
            bag.info(f"{REALSENSE}/color/camera_info", t, intr, d, frame=frame)
            bag.frame_image(f"{REALSENSE}/aligned_depth_to_color/image_raw", t, "16UC1", mm, frame)
            bag.info(f"{REALSENSE}/aligned_depth_to_color/camera_info", t, intr, d, frame=frame)
            bag.frame_image(f"{REALSENSE}/depth/image_rect_raw", t, "16UC1", mm, "depth_frame")
            bag.info(f"{REALSENSE}/depth/camera_info", t, SMALL, frame="depth_frame")
            bag.frame_image(f"{REALSENSE}/infra1/image_rect_raw", t, "mono8", rgb[..., 0], "ir")
    with open_sequence(path) as src:
        facts = src.describe()
        assert facts["guessed_topics"] == {
            "RGB": f"{REALSENSE}/color/image_raw",
            "depth": f"{REALSENSE}/aligned_depth_to_color/image_raw",
            "camera_info": f"{REALSENSE}/color/camera_info",
        }
        assert src.intrinsics == intr.with_distortion(d) and src.intrinsics.distortion == d
        np.testing.assert_allclose(src[1].depth, 1.01, atol=1e-6)


def test_an_ambiguous_bag_reports_every_missing_topic_in_one_message(tmp_path):
    path = tmp_path / "two_cameras.bag"
    with DriverBag(path, "ros1") as bag:
        for cam in ("/cam_a", "/cam_b"):
            rgb, depth = _images(48, 64, 0)
            bag.frame_image(f"{cam}/color/image_raw", T0_NS, "rgb8", rgb, cam)
            bag.frame_image(f"{cam}/depth/image_raw", T0_NS, "32FC1", depth, cam)
            bag.info(f"{cam}/color/camera_info", T0_NS, SMALL)
    with pytest.raises(FormatError) as info:
        BagSource(path)
    message = str(info.value)
    assert "\n" not in message and str(path) in message
    for needle in (
        f"no RGB topic {RGB_TOPIC} and no single guess (/cam_a/color/image_raw, "
        "/cam_b/color/image_raw: choose one with --rgb-topic)",
        f"no depth topic {DEPTH_TOPIC} and no single guess",
        f"no camera_info topic {INFO_TOPIC} and no single guess",
        "CameraInfo topics: /cam_a/color/camera_info, /cam_b/color/camera_info",
    ):
        assert needle in message, message
    # Choosing the colour topic settles the camera_info (beside it); depth stays ambiguous.
    with pytest.raises(FormatError) as info:
        BagSource(path, ReadOptions(rgb_topic="/cam_b/color/image_raw"))
    assert "no RGB topic" not in str(info.value) and "no camera_info" not in str(info.value)
    assert "no depth topic" in str(info.value)
    options = ReadOptions(rgb_topic="/cam_b/color/image_raw", depth_topic="/cam_b/depth/image_raw")
    with BagSource(path, options) as src:
        assert src.describe()["guessed_topics"] == {"camera_info": "/cam_b/color/camera_info"}


def test_an_explicit_topic_is_never_replaced_by_a_guess():
    topics = {
        "/cam/color/image_raw": "sensor_msgs/msg/Image",
        "/cam/depth/image_raw": "sensor_msgs/msg/Image",
    }
    choice = choose_topics(topics, "/cam/rgb", "/cam/depth/image_raw", None, {"RGB": False})
    assert choice.rgb is None and choice.problems == [
        "no RGB topic /cam/rgb (did you mean /cam/color/image_raw?)"
    ]


def test_a_depth_topic_holding_colour_says_what_it_holds(tmp_path):
    path = tmp_path / "fetch.bag"
    with DriverBag(path, "ros1") as bag:
        rgb, depth = _images(48, 64, 0)
        bag.frame_image(RGB_TOPIC, T0_NS, "rgb8", rgb, "cam")
        bag.frame_image("/head_camera/rgb/image_rect_color", T0_NS, "bgr8", rgb, "cam")
        bag.frame_image(DEPTH_TOPIC, T0_NS, "32FC1", depth, "cam")
        bag.frame_image("/head_camera/depth/image_raw", T0_NS, "32FC1", depth, "cam_depth")
        bag.info(INFO_TOPIC, T0_NS, SMALL)
    options = ReadOptions(depth_topic="/head_camera/rgb/image_rect_color")
    with pytest.raises(FormatError) as info:
        BagSource(path, options)
    assert (
        "the depth topic /head_camera/rgb/image_rect_color holds colour images "
        "(sensor_msgs/msg/Image, encoding 'bgr8'), not depth (16UC1, 32FC1 or "
        f"compressedDepth); depth topics in the bag: /head_camera/depth/image_raw, {DEPTH_TOPIC}"
    ) in str(info.value)
    with pytest.raises(FormatError, match="the RGB and depth topics are both"):
        BagSource(path, ReadOptions(depth_topic=RGB_TOPIC))
    with pytest.raises(FormatError, match=r"the RGB topic .* holds depth images .*'32FC1'"):
        BagSource(path, ReadOptions(rgb_topic="/head_camera/depth/image_raw"))


def test_a_bag_of_point_clouds_says_which_message_types_it_has(tmp_path):
    path = tmp_path / "clouds.bag"
    with DriverBag(path, "ros1") as bag:
        for i in range(3):
            bag.point_cloud("/camera/depth/points", T0_NS + i * DT_NS)
            bag.point_cloud("/camera/depth_registered/points", T0_NS + i * DT_NS)
        bag.tf(T0_NS, [("/world", "/kinect", np.eye(4))])
    with pytest.raises(FormatError) as info:
        BagSource(path)
    assert (
        "no image topics (sensor_msgs/Image or CompressedImage): the bag holds "
        "sensor_msgs/msg/PointCloud2 (/camera/depth/points, /camera/depth_registered/points); "
        "tf/msg/tfMessage (/tf)"
    ) in str(info.value)


# ---------------------------------------------------------------- distortion round trips


@pytest.mark.parametrize("name", ["d.bag", "d.mcap", "d_tum"])
def test_distortion_is_written_and_read_back(tmp_path, name):
    intr = SMALL.with_distortion((0.2, -0.5, 0.001, 0.002, 0.3))
    frames = list(make_frames(2, intrinsics=intr, with_gt=False))
    write_sequence(tmp_path / name, iter(frames))
    with open_sequence(tmp_path / name) as src:
        assert src.intrinsics == intr and src[1].intrinsics.distortion == intr.distortion
    # Writing a pinhole camera stays as before: five zeros in camera_info, no key in files.
    write_sequence(tmp_path / f"p_{name}", make_frames(1, with_gt=False))
    with open_sequence(tmp_path / f"p_{name}") as src:
        assert src.intrinsics == SMALL and src.intrinsics.distortion is None


def test_rational_polynomial_and_unsupported_models_in_camera_info(tmp_path):
    path = tmp_path / "models.bag"
    d8 = (0.1, 0.01, 0.0, 0.0, 0.001, 0.05, 0.005, 0.0005)
    with DriverBag(path, "ros1") as bag:
        rgb, depth = _images(48, 64, 0)
        bag.frame_image(RGB_TOPIC, T0_NS, "rgb8", rgb, "cam")
        bag.frame_image(DEPTH_TOPIC, T0_NS, "32FC1", depth, "cam")
        bag.info(INFO_TOPIC, T0_NS, SMALL, d8, model="rational_polynomial")
        bag.info("/fisheye/camera_info", T0_NS, SMALL, (0.1, 0.01, 0, 0), model="equidistant")
    with BagSource(path) as src:
        assert src.intrinsics.distortion == d8
        assert src.intrinsics.distortion_model == "rational_polynomial"
    with pytest.raises(FormatError, match="distortion model 'equidistant' is not supported"):
        BagSource(path, ReadOptions(camera_info_topic="/fisheye/camera_info"))


@pytest.mark.parametrize("name", ["o.bag", "o.mcap", "o_tum"])
def test_colour_depth_offsets_survive_conversion(tmp_path, name):
    """A frame's depth stamp (depth_timestamp_ns) is written and read back, so converting a
    real camera's sequence keeps its colour-depth offsets."""
    offsets = [12_000_000, -3_000_000, 8_500_000]
    frames = []
    for frame, off in zip(make_frames(3, with_gt=False), offsets, strict=True):
        frame.depth_timestamp_ns = frame.timestamp_ns + off
        frames.append(frame)
    write_sequence(tmp_path / name, iter(frames))
    with open_sequence(tmp_path / name) as src:
        assert src.rgb_depth_offsets_ns().tolist() == offsets
        assert [src[i].depth_offset_ns for i in range(3)] == offsets
        assert [src[i].timestamp_ns for i in range(3)] == [f.timestamp_ns for f in frames]
