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


#: Sampling tolerances: this many standard errors (two-sided normal tail 6e-5 per check).
K_SE = 4.0
#: First-order error prediction: the neglected terms are products of two drawn errors (< 1e-3 rad x 1e-3 m, or
#: (1e-3 rad)^2 x 1 m for the 0.1 mm / 0.01 deg draws), far below this.
ATOL_SECOND_ORDER_M = 1e-6
#: Finite-difference steps for the tip's sensitivity to the kinematic parameters (exact for origins, which act linearly).
STEP_ORIGIN_M = 1e-6
STEP_ZERO_RAD = 1e-7


def _tip_sensitivities(robot, joints_rad) -> np.ndarray:
    """(V, 3, 24) d tip / d parameter at each joint vector, by finite differences of ``Robot.perturbed``.

    Parameters: the 6 joint origins' x, y, z (metres, row-major as ``joint_origin_offsets_m``), then the 6 joint zeros (radians).
    """
    nominal = np.array([robot.fk(q, "tcp")[:3, 3] for q in joints_rad])
    columns = []
    for j in range(24):
        if j < 18:
            origins = np.zeros((6, 3))
            origins.flat[j] = STEP_ORIGIN_M
            moved, step = robot.perturbed(joint_origin_offsets_m=origins), STEP_ORIGIN_M
        else:
            zeros = np.zeros(6)
            zeros[j - 18] = STEP_ZERO_RAD
            moved, step = robot.perturbed(joint_zero_offsets_rad=zeros), STEP_ZERO_RAD
        columns.append((np.array([moved.fk(q, "tcp")[:3, 3] for q in joints_rad]) - nominal) / step)
    return np.stack(columns, axis=-1)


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
    d_mm = np.concatenate(d).ravel() * 1e3
    n = d_mm.size  # 8 seeds x 15 touches x 3 axes, independent N(0, 0.3 mm) by the model
    # Sampling errors of n normal draws: the mean's is sigma / sqrt(n), the standard deviation's sigma / sqrt(2 n).
    assert abs(np.mean(d_mm)) < K_SE * 0.3 / np.sqrt(n)
    assert np.std(d_mm) == pytest.approx(0.3, abs=K_SE * 0.3 / np.sqrt(2 * n))


def test_absolute_accuracy_reports_with_the_nominal_model(robot, program):
    model = RobotErrorModel(absolute_accuracy=True, tcp_error_m=0.2e-3, touch_sigma_m=0.0, repeatability_sigma_m=0.0)
    streams = robot_streams(np.random.SeedSequence(1))
    arm = make_arm(robot, model, streams)
    touches = touch_with_errors(arm, program.joints_rad, program.true_touch_base, model, streams)
    for q, phys, rep in zip(touches.joints_rad, touches.physical_base, touches.reported_base):
        np.testing.assert_allclose(arm.physical.fk(q, "tcp")[:3, 3], phys, atol=1e-9)  # the real tip is on the corner
        np.testing.assert_allclose(robot.fk(q, "tcp")[:3, 3], rep, atol=1e-12)  # the controller reports the nominal model
    # Each touch's error is, to first order, the tip's sensitivity to each drawn parameter times its draw,
    # plus the TCP offset along the nominal tool axes; second-order terms are below (1e-3 rad)^2 x 1 m.
    sens = _tip_sensitivities(robot, touches.joints_rad)
    draws = np.concatenate([arm.joint_origin_offsets_m.ravel(), arm.joint_zero_offsets_rad])
    predicted = -(sens @ draws) - np.array([robot.fk(q, "tcp")[:3, :3] @ arm.tcp_offset_m for q in touches.joints_rad])
    np.testing.assert_allclose(touches.reported_base - touches.physical_base, predicted, atol=ATOL_SECOND_ORDER_M)
    # The documented class of an uncalibrated small arm: the mean square error over the program's joints of
    # 40 drawn arms against its expectation for the model's sigmas, a Gaussian quadratic form xi' M xi / V
    # (mean tr(M) / V, variance 2 tr(M^2) / V^2 per arm).
    absolute = model.only("absolute_accuracy")
    rms = [absolute_error_rms_mm(make_arm(robot, absolute, robot_streams(np.random.SeedSequence(s))), program.joints_rad) for s in range(40)]
    sigmas = np.concatenate([np.full(18, absolute.link_sigma_m), np.full(6, absolute.joint_zero_sigma_rad)])
    b = _tip_sensitivities(robot, program.joints_rad) * sigmas  # (V, 3, 24) per standard normal draw
    m = np.einsum("vij,vik->jk", b, b)
    v = len(program.joints_rad)
    expected_mm2, se_mm2 = np.trace(m) / v * 1e6, np.sqrt(2 * np.trace(m @ m) / len(rms)) / v * 1e6
    assert np.mean(np.square(rms)) == pytest.approx(expected_mm2, abs=K_SE * se_mm2)
    assert 0.3 < np.sqrt(expected_mm2) < 1.0  # a few tenths of a millimetre
    # Issue 29: the class value the calibrator states for such an arm (per axis) holds its per-axis RMS at the touches, within 25 %;
    # a calibrated arm's errors are those scaled by the calibration's ratio, and so is its class value.
    import calib

    per_axis_mm = np.sqrt(expected_mm2 / 3.0)
    assert calib.arm_accuracy_m("uncalibrated") * 1e3 == pytest.approx(per_axis_mm, rel=0.25)
    calibrated = RobotErrorModel.of_arm("calibrated")
    assert calibrated.link_sigma_m == pytest.approx(absolute.link_sigma_m * calib.CALIBRATED_OVER_UNCALIBRATED)
    assert calibrated.kinematics == "calibrated" and RobotErrorModel.of_arm("uncalibrated").kinematics == "uncalibrated" == absolute.kinematics
    assert RobotErrorModel().kinematics == "calibrated"  # the twin's exact arm, a calibrated arm idealised
    assert calib.arm_accuracy_m("calibrated") * 1e3 == pytest.approx(per_axis_mm * calib.CALIBRATED_OVER_UNCALIBRATED, rel=0.25)


def test_an_arm_of_a_class_has_the_class_value_at_its_touches(robot, program):
    """Issue 29: an arm named by its kinematics' state (``RobotErrorModel.of_arm``) is one of that state's class, on every
    robot: its kinematic errors' per-axis RMS at the touches is the class value the calibrator states. The propagation
    that scales them (``kinematic_sigma_m``) is the tests' own sensitivities' quadratic form; 40 drawn arms of each
    class give the class value within their sampling error (the quadratic form's, as above, times the scale)."""
    from sim.cell.robot_errors import kinematic_sigma_m

    shape = RobotErrorModel(absolute_accuracy=True)
    sigmas = np.concatenate([np.full(18, shape.link_sigma_m), np.full(6, shape.joint_zero_sigma_rad)])
    b = _tip_sensitivities(robot, program.joints_rad) * sigmas
    m = np.einsum("vij,vik->jk", b, b)
    v = len(program.joints_rad)
    assert kinematic_sigma_m(robot, shape, program.joints_rad) == pytest.approx(np.sqrt(np.trace(m) / v / 3.0), rel=1e-4)
    for kinematics in calib.ARM_KINEMATICS:
        model = RobotErrorModel.of_arm(kinematics)
        assert model.accuracy_class_m == calib.arm_accuracy_m(kinematics) and model.kinematics == kinematics
        factor = model.accuracy_class_m / kinematic_sigma_m(robot, model, program.joints_rad)
        rms = [absolute_error_rms_mm(make_arm(robot, model, robot_streams(np.random.SeedSequence(s)), program.joints_rad), program.joints_rad) for s in range(40)]
        per_axis_ms_mm2 = np.mean(np.square(rms)) / 3.0
        se_mm2 = factor**2 * np.sqrt(2 * np.trace(m @ m) / len(rms)) / v * 1e6 / 3.0 * (model.link_sigma_m / shape.link_sigma_m) ** 2
        assert per_axis_ms_mm2 == pytest.approx((model.accuracy_class_m * 1e3) ** 2, abs=K_SE * se_mm2), kinematics
    with pytest.raises(ValueError, match="needs the touches' joints"):
        make_arm(robot, RobotErrorModel.of_arm("uncalibrated"), robot_streams(np.random.SeedSequence(0)))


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
    # 45 columns of 200 normal draws, each about its own mean: 45 x 199 degrees of freedom. The standard deviation
    # (ddof 0) is sigma sqrt(199/200), with a relative sampling error of 1 / sqrt(2 dof).
    dof = 45 * 199
    expected = DEFAULT_REPEATABILITY_SIGMA_MM * np.sqrt(199 / 200)
    assert np.std(tips - tips.mean(axis=0)) * 1e3 == pytest.approx(expected, rel=K_SE / np.sqrt(2 * dof))


def test_model_rejects_bad_magnitudes():
    with pytest.raises(ValueError, match="touch_sigma_m"):
        RobotErrorModel(touch_sigma_m=-1e-3)
    with pytest.raises(ValueError, match="tcp_error_m"):
        RobotErrorModel.from_mm(tcp_error_mm=float("nan"))
    with pytest.raises(ValueError, match="unknown robot error source"):
        RobotErrorModel().only("gravity")
