"""The robot's error model: perturbed kinematics, touches with errors, replays."""

from __future__ import annotations

import numpy as np
import pytest

import calib
from robots import load_robot
from sim.cell.robot_errors import (DEFAULT_REPEATABILITY_SIGMA_MM, RobotErrorModel, absolute_error_rms_mm, make_arm, replay_taught_points,
                               robot_streams, touch_with_errors)
from sim.cell.scene import Scene, TargetPlacement
from sim.cell.touch import touch_vertices


@pytest.fixture(scope="module")
def robot():
    return load_robot("lrmate200id")


@pytest.fixture(scope="module")
def program(robot):
    with Scene(robot, calib.load_target(), TargetPlacement()) as scene:
        scene.set_joints(robot.ready_rad)
        return touch_vertices(scene, q_start_rad=np.asarray(robot.ready_rad))


def test_perturbed_model_zero_offsets_are_joint_angle_offsets(robot):
    rng = np.random.default_rng(3)
    dq = rng.normal(0, 1e-3, 6)
    physical = robot.perturbed(joint_zero_offsets_rad=dq)
    for _ in range(5):
        q = rng.uniform(robot.lower_rad, robot.upper_rad) * 0.5
        np.testing.assert_allclose(physical.fk(q, "tcp"), robot.fk(q + dq, "tcp"), atol=1e-12)
    # the nominal robot is untouched
    assert not np.allclose(physical.fk(np.zeros(6), "tcp"), robot.fk(np.zeros(6), "tcp"))


def test_perturbed_model_moves_frames_and_joint_origins(robot):
    q = np.array([0.2, -0.3, 0.1, 0.4, -0.6, 0.3])
    shifted = robot.perturbed(frame_offsets_m={"tcp": [0.0, 0.0, 0.01]})
    nominal = robot.fk(q, "tcp")
    np.testing.assert_allclose(shifted.fk(q, "tcp")[:3, 3], nominal[:3, 3] + 0.01 * nominal[:3, 2], atol=1e-12)
    # a joint origin moved by 1 mm along its parent's x moves the tip by exactly 1 mm (rigid chain beyond it)
    origins = np.zeros((6, 3))
    origins[1, 0] = 1e-3
    moved = robot.perturbed(joint_origin_offsets_m=origins)
    assert np.linalg.norm(moved.fk(q, "tcp")[:3, 3] - nominal[:3, 3]) == pytest.approx(1e-3, rel=1e-9)
    with pytest.raises(ValueError, match="shape"):
        robot.perturbed(joint_origin_offsets_m=np.zeros(3))


def test_error_free_touches_are_the_corners(robot, program):
    model = RobotErrorModel().off()
    streams = robot_streams(np.random.SeedSequence(0))
    touches = touch_with_errors(make_arm(robot, model, streams), program.joints_rad, program.true_touch_base, model, streams)
    assert np.abs(touches.reported_base - program.true_touch_base).max() < 1e-9


def test_touch_error_has_the_configured_size(robot, program):
    model = RobotErrorModel(touch_sigma_m=0.3e-3).only("touch")
    d = []
    for seed in range(8):
        streams = robot_streams(np.random.SeedSequence(seed))
        t = touch_with_errors(make_arm(robot, model, streams), program.joints_rad, program.true_touch_base, model, streams)
        d.append(t.reported_base - program.true_touch_base)
    sigma = np.std(np.concatenate(d)) * 1e3
    assert 0.25 < sigma < 0.35  # 360 draws: the standard error of sigma is 4 %


def test_absolute_accuracy_reports_with_the_nominal_model(robot, program):
    model = RobotErrorModel(absolute_accuracy=True, tcp_error_m=0.2e-3, touch_sigma_m=0.0, repeatability_sigma_m=0.0)
    streams = robot_streams(np.random.SeedSequence(1))
    arm = make_arm(robot, model, streams)
    touches = touch_with_errors(arm, program.joints_rad, program.true_touch_base, model, streams)
    for q, phys, rep in zip(touches.joints_rad, touches.physical_base, touches.reported_base):
        np.testing.assert_allclose(arm.physical.fk(q, "tcp")[:3, 3], phys, atol=1e-9)  # the real tip is on the corner
        np.testing.assert_allclose(robot.fk(q, "tcp")[:3, 3], rep, atol=1e-12)  # the controller reports the nominal model
    err = np.linalg.norm(touches.reported_base - touches.physical_base, axis=1) * 1e3
    assert 0.05 < err.mean() < 2.0
    # the documented class of an uncalibrated small arm: a few tenths of a millimetre
    rms = [absolute_error_rms_mm(make_arm(robot, model.only("absolute_accuracy"), robot_streams(np.random.SeedSequence(s))), program.joints_rad)
           for s in range(10)]
    assert 0.15 < np.sqrt(np.mean(np.square(rms))) < 1.0


def test_sources_draw_from_their_own_streams(robot, program):
    full = RobotErrorModel(absolute_accuracy=True, tcp_error_m=0.2e-3)
    alone = full.only("touch")
    ss = np.random.SeedSequence(7)
    a = touch_with_errors(make_arm(robot, alone, robot_streams(ss)), program.joints_rad, program.true_touch_base, alone, robot_streams(ss))
    s2 = robot_streams(ss)
    b = touch_with_errors(make_arm(robot, full, s2), program.joints_rad, program.true_touch_base, full, s2)
    np.testing.assert_array_equal(a.physical_base, b.physical_base)  # same operator errors with or without the other sources
    assert not np.allclose(a.reported_base, b.reported_base)


def test_replays_scatter_with_the_repeatability(robot, program):
    model = RobotErrorModel()
    arm = make_arm(robot, model, robot_streams(np.random.SeedSequence(0)))
    tips = replay_taught_points(arm, program.joints_rad, 200, model, np.random.default_rng(0))
    assert tips.shape == (200, 15, 3)
    assert np.std(tips - tips.mean(axis=0)) * 1e3 == pytest.approx(DEFAULT_REPEATABILITY_SIGMA_MM, rel=0.05)


def test_model_rejects_bad_magnitudes():
    with pytest.raises(ValueError, match="touch_sigma_m"):
        RobotErrorModel(touch_sigma_m=-1e-3)
    with pytest.raises(ValueError, match="tcp_error_m"):
        RobotErrorModel.from_mm(tcp_error_mm=float("nan"))
    with pytest.raises(ValueError, match="unknown robot error source"):
        RobotErrorModel().only("gravity")
