"""Joint trajectories: the speed profile, the joint limits, sampling."""

from __future__ import annotations

import numpy as np
import pytest

from gtsam_ip.robot.trajectory import time_parameterise

V = np.array([1.0, 0.5, 2.0])
A = np.array([2.0, 1.0, 4.0])


def finite_differences(traj, dt=1e-3):
    t = np.arange(0.0, traj.duration + dt, dt)
    q = np.array([traj.sample(x)[0] for x in t])
    qd = np.diff(q, axis=0) / dt
    return t, q, qd, np.diff(qd, axis=0) / dt


def test_a_joint_move_is_synchronised_and_within_the_limits():
    q0, q1 = np.zeros(3), np.array([1.0, -0.2, 0.5])
    traj = time_parameterise(np.vstack([q0, q1]), V, A)
    t, q, qd, qdd = finite_differences(traj)
    np.testing.assert_allclose(q[0], q0)
    np.testing.assert_allclose(traj.sample(traj.duration)[0], q1)
    assert np.all(np.abs(qd) <= V * 1.001)
    assert np.all(np.abs(qdd) <= A * 1.01)
    # Joint 0 sets the pace: it reaches its velocity limit; all joints move in proportion.
    assert np.abs(qd[:, 0]).max() == pytest.approx(1.0, rel=1e-3)
    progress = (q - q0) / (q1 - q0)
    np.testing.assert_allclose(progress[:, 1], progress[:, 0], atol=1e-9)
    # Trapezoid: 0.5 s up to speed, 0.5 s cruising, 0.5 s down.
    assert traj.duration == pytest.approx(1.5, abs=1e-9)
    np.testing.assert_allclose(traj.peak_joint_speeds(), [1.0, 0.2, 0.5], rtol=1e-9)


def test_a_short_move_is_a_triangle_and_a_path_keeps_its_tool_speed():
    traj = time_parameterise(np.vstack([np.zeros(3), [0.1, 0.0, 0.0]]), V, A)
    assert traj.duration == pytest.approx(2 * np.sqrt(0.1 / 2.0))  # never reaches 1 rad/s
    assert traj.sample(traj.duration / 2)[1][0] == pytest.approx(np.sqrt(2.0 * 0.1), rel=1e-9)
    # A path timed by its own parameter (say, the tool's distance): the requested speed is
    # kept where the joints allow it, lowered where they do not.
    knots = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.02, 0.01, 0.0]])
    s = np.array([0.0, 0.05, 0.1])
    slow = time_parameterise(knots, V, A, s=s, speed=0.07, accel=0.25)
    assert slow.speed == 0.07 and slow.accel == 0.25
    fast = time_parameterise(knots, V * 0.01, A, s=s, speed=0.07, accel=0.25)
    assert fast.speed == pytest.approx(0.01 * 0.5 / 0.2)  # joint 1 on the second piece
    _, _, qd, _ = finite_differences(fast)
    assert np.all(np.abs(qd) <= V * 0.01 * 1.001)


def test_degenerate_and_bad_input():
    still = time_parameterise(np.zeros((2, 3)), V, A)
    assert still.duration == 0.0
    np.testing.assert_array_equal(still.sample(1.0)[0], np.zeros(3))
    with pytest.raises(ValueError, match="limits"):
        time_parameterise(np.zeros((2, 3)), -V, A)
    with pytest.raises(ValueError, match="match"):
        time_parameterise(np.zeros((2, 2)), V, A)
