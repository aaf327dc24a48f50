"""Choosing a bag's colour, depth and camera_info topics, by name and message type.

The defaults are Fetch's head-camera topics. A bag from another camera (the TUM benchmark's
bags, a RealSense ROS 2 driver, ...) names them otherwise: when a default is absent, the
topic is guessed from the bag's topics when exactly one candidate fits (a warning names
what was chosen), and every role that cannot be settled is reported in one message.
Pure functions over ``{topic: message type}``; :mod:`gtsam_ip.io.rosbag` applies them.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
IMAGE_TYPES = (IMAGE, COMPRESSED_IMAGE)
#: image_transport sub-topics, per role, in order of preference after the raw topic.
TRANSPORTS = {"RGB": ("/compressed",), "depth": ("/compressedDepth", "/compressed")}
_ALL_TRANSPORTS = ("/compressedDepth", "/compressed", "/theora")


def _segments(topic: str) -> list[str]:
    return [s for s in topic.lower().split("/") if s]


def _base(topic: str) -> str:
    """The topic without its image_transport suffix."""
    for suffix in _ALL_TRANSPORTS:
        if topic.endswith(suffix):
            return topic[: -len(suffix)]
    return topic


def _namespace(topic: str) -> str:
    return _base(topic).rsplit("/", 1)[0]


def is_depth_name(topic: str) -> bool:
    return any("depth" in s for s in _segments(topic))


def is_registered_depth_name(topic: str) -> bool:
    """Depth registered to (aligned with) the colour camera, by the drivers' names."""
    return any(k in s for s in _segments(topic) for k in ("registered", "aligned"))


def _is_other_stream(topic: str) -> bool:
    """Infrared, ground truth and other streams that are neither colour nor depth."""
    segs = _segments(topic)
    if segs and segs[0] == "ground_truth":
        return True
    return any(s.startswith(("ir", "infra", "fisheye", "confidence")) for s in segs)


def _is_colour_name(topic: str) -> bool:
    return any(k in s for s in _segments(topic) for k in ("rgb", "color", "colour"))


def _one_per_stream(topics: list[str], role: str) -> list[str]:
    """One topic per image stream: the raw topic, else its preferred transport."""
    by_base: dict[str, list[str]] = {}
    for t in topics:
        by_base.setdefault(_base(t), []).append(t)
    order = ("",) + TRANSPORTS[role]
    out = []
    for base, group in sorted(by_base.items()):
        ranked = sorted(
            group,
            key=lambda t: order.index(t[len(base) :]) if t[len(base) :] in order else len(order),
        )
        out.append(ranked[0])
    return out


def colour_candidates(topics: dict[str, str]) -> list[str]:
    """Image topics that may carry the colour stream, most likely ones only."""
    images = [
        t
        for t, m in topics.items()
        if m in IMAGE_TYPES and not is_depth_name(t) and not _is_other_stream(t)
    ]
    images = _one_per_stream(images, "RGB")
    named = [t for t in images if _is_colour_name(t)]
    return named or images


def depth_candidates(topics: dict[str, str], rgb_topic: str | None = None) -> list[str]:
    """Image topics that may carry depth registered to colour, most likely ones only."""
    images = [
        t
        for t, m in topics.items()
        if m in IMAGE_TYPES and is_depth_name(t) and not _is_other_stream(t)
    ]
    images = _one_per_stream(images, "depth")
    registered = [t for t in images if is_registered_depth_name(t)]
    return registered or images


def camera_info_candidates(topics: dict[str, str], rgb_topic: str | None) -> list[str]:
    """CameraInfo topics, those beside the colour topic first (``/camera/rgb/camera_info``
    for ``/camera/rgb/image_color``) when there are any."""
    infos = sorted(t for t, m in topics.items() if m == CAMERA_INFO)
    if rgb_topic is not None:
        beside = [t for t in infos if t.rsplit("/", 1)[0] == _namespace(rgb_topic)]
        if beside:
            return beside
    return infos


@dataclass
class TopicChoice:
    """The topics chosen per role (None where it could not be settled), the roles guessed
    and, for the others, what was wrong."""

    rgb: str | None = None
    depth: str | None = None
    camera_info: str | None = None
    guessed: dict[str, str] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)


def _find(topics: dict[str, str], wanted: str, role: str, choice: TopicChoice) -> str | None:
    """``wanted`` or its image_transport sub-topic if present (a wrong type is a problem)."""
    for topic in (wanted, *(wanted + s for s in TRANSPORTS[role])):
        if topic in topics:
            if topics[topic] not in IMAGE_TYPES:
                choice.problems.append(
                    f"{role} topic {topic} carries {topics[topic]}, "
                    "not sensor_msgs/Image or sensor_msgs/CompressedImage"
                )
                return None
            return topic
    return None


def _settle(
    choice: TopicChoice,
    role: str,
    wanted: str,
    candidates: list[str],
    may_guess: bool,
    option: str,
    close_to: list[str],
) -> str | None:
    if may_guess and len(candidates) == 1:
        choice.guessed[role] = candidates[0]
        return candidates[0]
    problem = f"no {role} topic {wanted}"
    if may_guess and len(candidates) > 1:
        problem += f" and no single guess ({', '.join(candidates)}: choose one with {option})"
    else:
        close = difflib.get_close_matches(wanted, close_to, n=1, cutoff=0.5)
        if close:
            problem += f" (did you mean {close[0]}?)"
        elif may_guess:
            problem += f" and nothing that looks like one (give {option})"
    choice.problems.append(problem)
    return None


def choose_topics(
    topics: dict[str, str],
    rgb: str,
    depth: str,
    camera_info: str | None,
    guess: dict[str, bool],
) -> TopicChoice:
    """The RGB, depth and (unless ``camera_info`` is None: not needed) camera_info topics.

    A wanted topic present (or its image_transport sub-topic) is taken as it is; an absent
    one is guessed when ``guess[role]`` (the option was left at its default) and exactly
    one candidate fits. ``problems`` holds one phrase per role left unsettled.
    """
    choice = TopicChoice()
    images = sorted(t for t, m in topics.items() if m in IMAGE_TYPES)
    problems_before = len(choice.problems)
    choice.rgb = _find(topics, rgb, "RGB", choice)
    if choice.rgb is None and len(choice.problems) == problems_before:
        same_kind = [t for t in images if not is_depth_name(t)] or images
        choice.rgb = _settle(
            choice,
            "RGB",
            rgb,
            colour_candidates(topics),
            guess.get("RGB", False),
            "--rgb-topic",
            same_kind,
        )
    problems_before = len(choice.problems)
    choice.depth = _find(topics, depth, "depth", choice)
    if choice.depth is None and len(choice.problems) == problems_before:
        same_kind = [t for t in images if is_depth_name(t)] or images
        choice.depth = _settle(
            choice,
            "depth",
            depth,
            depth_candidates(topics, choice.rgb),
            guess.get("depth", False),
            "--depth-topic",
            same_kind,
        )
    if camera_info is not None:
        if topics.get(camera_info) == CAMERA_INFO:
            choice.camera_info = camera_info
        elif camera_info in topics:
            choice.problems.append(
                f"camera_info topic {camera_info} carries {topics[camera_info]}, "
                "not sensor_msgs/CameraInfo"
            )
        else:
            infos = sorted(t for t, m in topics.items() if m == CAMERA_INFO)
            choice.camera_info = _settle(
                choice,
                "camera_info",
                camera_info,
                camera_info_candidates(topics, choice.rgb),
                guess.get("camera_info", False),
                "--camera-info-topic or give the intrinsics (--camera, --intrinsics)",
                infos,
            )
    return choice


def describe_types(topics: dict[str, str], limit: int = 8) -> str:
    """``msgtype (topic, ...)`` for the message types of a bag, most topics first."""
    by_type: dict[str, list[str]] = {}
    for t, m in sorted(topics.items()):
        by_type.setdefault(m, []).append(t)
    parts = []
    for m, ts in sorted(by_type.items(), key=lambda kv: (-len(kv[1]), kv[0]))[:limit]:
        shown = ", ".join(ts[:3]) + (f", +{len(ts) - 3} more" if len(ts) > 3 else "")
        parts.append(f"{m} ({shown})")
    if len(by_type) > limit:
        parts.append(f"{len(by_type) - limit} more types")
    return "; ".join(parts) if parts else "no messages"
