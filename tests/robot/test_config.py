"""The robot configuration section: defaults, YAML-style loading, ranges, docs."""

from __future__ import annotations

import pytest

from gtsam_ip.config_doc import describe
from gtsam_ip.errors import ConfigError
from gtsam_ip.robot.config import IKConfig, RobotConfig


def test_defaults_round_trip_and_are_documented():
    cfg = RobotConfig()
    assert RobotConfig.from_dict(cfg.to_dict()) == cfg
    assert cfg.ik.time_budget_s == 0.005 and cfg.ik.position_tolerance_m == 1e-5
    fields = describe(cfg)
    assert {f.path for f in fields} >= {"ik.backend", "ik.damping", "collision.cloud_resolution_m"}
    assert all(f.doc for f in fields)


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        ({"ik": {"backend": "kdl"}}, "backend"),
        ({"ik": {"time_budget_s": 0.0}}, "time_budget_s"),
        ({"collision": {"cloud_resolution_m": -1.0}}, "cloud_resolution_m"),
        ({"ik": {"nope": 1}}, "nope"),
    ],
)
def test_bad_values_are_config_errors(data, needle):
    with pytest.raises(ConfigError, match=needle):
        RobotConfig.from_dict(data, "robot.yaml")


def test_sections_are_frozen():
    with pytest.raises(AttributeError):
        IKConfig().damping = 1.0  # type: ignore[misc]
