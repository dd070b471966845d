"""KinectFusion keeps track at any noise the Kinect can have, and a scan it cannot fuse is a result, not a crash.

The twin's own Kinect scans (the default 12 frames, grown to 24 where the first frame is noisy; every error on) at 0.5 to 3
times the profile's noise (two seeds each at 2 and 3 times), and at 1.5 m (a UR10, the one arm of the zoo that reaches that view): no frame may be dropped and the
tracking may drift by at most a quarter of the scan's own motion. The fusion never sees the noise scale: its
tracking tests scale the datasheet's sigma(z, theta) by the size it estimates from the first frame, and that
estimate is checked against the scaled model's own expected sigma (an independent, analytic value).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from calib import InputError

from sim.cell.scene import Scene
from sim.sensors.camera import PROFILES
from sim.sensors.fusion import DepthNoise, TrackingLostError
from sim.twin.capture import ScanOptions, capture
from sim.twin.run import TwinConfig, sensor_model
from sim.twin.views import resolve_cell

KINECT = PROFILES["kinect360"]
#: "Keeps track": the largest tracking error of any frame, against the scan's motion (about 40 mm at 0.9 m).
MAX_DRIFT_MM = 10.0
MAX_DRIFT_DEG = 1.0
#: The estimated noise size against the expected one (second differences of one frame).
NOISE_ESTIMATE_TOLERANCE = 0.15


def _scan(config: TwinConfig, seed: int, scan: ScanOptions = ScanOptions()):
    cell = resolve_cell(config)
    model = sensor_model(KINECT, noise_scale=config.noise_scale)
    with Scene(cell.robot, cell.target, cell.placement) as scene:
        return capture(scene, KINECT, cell.capture_joints_rad, rng=np.random.default_rng(seed), model=model, scan=scan)


def _expected_scale(noise_scale: float, depth_m: np.ndarray) -> float:
    """The size of the scaled sensor's noise in units of the datasheet's, at the frame's median depth (head-on)."""
    z = float(np.median(depth_m[depth_m > 0]))
    datasheet = DepthNoise.from_sensor(KINECT.sensor, KINECT.intrinsics.fx_px)
    scaled = KINECT.sensor.scaled(noise_scale)
    step = datasheet.quantum_per_m * z**2
    true_sigma = np.hypot(float(scaled.sigma_z_m(z)), step / np.sqrt(12.0))
    return true_sigma / float(datasheet.sigma_m(z))


# One seed per noise level in the default run; a second seed (slow) doubles the draws at 2 and 3 times the noise, where the
# tracking is tried hardest and the scan grows (at the datasheet's noise every Kinect test of the suite scans).
@pytest.mark.parametrize("noise_scale,seed", [(0.5, 1), (1.0, 1), (2.0, 9), pytest.param(2.0, 10, marks=pytest.mark.slow), (3.0, 9),
                                              pytest.param(3.0, 10, marks=pytest.mark.slow)])
def test_scans_keep_track_at_any_noise_the_sensor_can_have(noise_scale: float, seed: int) -> None:
    cap = _scan(TwinConfig(camera="kinect360", noise_scale=noise_scale), seed)
    s = cap.stats
    assert s["frames_dropped"] == 0, cap.fusion.dropped
    assert s["drift_translation_mm_max"] < MAX_DRIFT_MM and s["drift_rotation_deg_max"] < MAX_DRIFT_DEG, s
    expected = _expected_scale(noise_scale, cap.depth_m)
    assert abs(s["noise_scale_estimated"] / expected - 1.0) < NOISE_ESTIMATE_TOLERANCE, (s["noise_scale_estimated"], expected)
    # The truncation follows the noise: at least 3 expected sigmas at the first frame's median depth, never below 4 voxels.
    assert s["sdf_trunc_mm"] >= 8.0 - 1e-9
    # A first frame noisier than twice the datasheet makes the scan twice as long (ScanOptions.noisy_frames), from the
    # estimate the fusion then uses.
    options = ScanOptions()
    assert s["frames"] == (options.noisy_frames if s["noise_scale_estimated"] > options.noisy_above else options.frames), s
    assert s["frames_planned"] == options.frames and len(cap.first_from_frame_true) == s["frames"]
    if noise_scale >= 3.0:
        assert s["frames"] == options.noisy_frames
    if noise_scale <= 1.0:
        assert s["frames"] == options.frames


@pytest.mark.parametrize("noise_scale,grows", [(3.0, True), (1.0, False)])
def test_a_scan_that_grows_is_the_longer_scan_bit_for_bit(noise_scale: float, grows: bool) -> None:
    """A 3-frame scan that may grow to 5: at three times the datasheet's noise it does, and its frames, poses and fused
    cloud are those of a 5-frame scan of the same seed, bit for bit; at the datasheet's noise it does not, and they are the
    3-frame scan's."""
    config = TwinConfig(camera="kinect360", noise_scale=noise_scale)
    short = ScanOptions(frames=3, static_frames=1, noisy_frames=None)
    adaptive = replace(short, noisy_frames=5)
    cap = _scan(config, 4, adaptive)
    expected = _scan(config, 4, replace(short, frames=5) if grows else short)
    assert cap.stats["frames"] == (5 if grows else 3) and cap.stats["frames_planned"] == 3
    assert (cap.stats["noise_scale_estimated"] > adaptive.noisy_above) == grows, cap.stats["noise_scale_estimated"]
    np.testing.assert_array_equal(cap.first_from_frame_true, expected.first_from_frame_true)
    np.testing.assert_array_equal(cap.cloud_camera, expected.cloud_camera)
    np.testing.assert_array_equal(cap.depth_m, expected.depth_m)


def test_scan_options_refuse_a_noisy_length_that_is_not_a_count() -> None:
    for bad in (0, -3, 2.5):
        with pytest.raises(InputError, match="noisy_frames must be a whole number"):
            ScanOptions(noisy_frames=bad)
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(InputError, match="noisy_above must be a finite noise scale"):
            ScanOptions(noisy_above=bad)


def test_a_scan_at_one_and_a_half_metres_keeps_track() -> None:
    config = TwinConfig(camera="kinect360", robot="ur10", camera_view=(1.5, 30.0))
    cap = _scan(config, 3)
    z = float(np.median(cap.depth_m[cap.depth_m > 0]))
    assert z > 1.3, f"the scan's median depth is {z:.2f} m"
    s = cap.stats
    assert s["frames_dropped"] == 0, cap.fusion.dropped
    assert s["drift_translation_mm_max"] < MAX_DRIFT_MM and s["drift_rotation_deg_max"] < MAX_DRIFT_DEG, s


def test_a_scan_that_cannot_be_fused_is_a_refused_sweep_row_and_a_one_line_cli_error(monkeypatch, tmp_path, capfd) -> None:
    """The failure is KinectFusion's own TrackingLostError (raised by the fusion on frames it cannot track, here frames
    with no depth); the sweep keeps it as a row, the CLI says it in one line with exit 2."""
    import sim.sensors.fusion as fusion
    from sim.cli import main
    from sim.sweeps.trial import run_trial

    real = fusion.fuse_depth_frames

    def blind_after_the_first(depths, intrinsics, *, options, progress=None):
        return real([depths[0]] + [np.zeros_like(d) for d in depths[1:]], intrinsics, options=options, progress=progress)

    monkeypatch.setattr(fusion, "fuse_depth_frames", blind_after_the_first)
    cell = {"camera": "kinect360", "robot": "lrmate200id", "noise_scale": 1.0, "touch_sigma_mm": 0.05, "repeatability_sigma_mm": 0.01,
            "tcp_error_mm": 0.0}
    row = run_trial({"cell": cell, "trial": 0, "seed": 1, "vertex_ids": None})
    assert row["status"].startswith("setup: KinectFusion lost track of 7 of 12 frames"), row["status"]  # the twin's scan, not the calibrator
    assert np.isnan(row["work_volume_rms_mm"]) and row["verdict"] == "fail"

    out = tmp_path / "demo"
    assert main(["demo", "--camera", "kinect360", "--out", str(out)]) == 2
    err = capfd.readouterr().err.strip().splitlines()  # progress lines ([cubecal] ...), then the error
    errors = [line for line in err if not line.startswith("[cubecal]")]
    assert len(errors) == 1 and errors[0].startswith("cubecal demo: error: KinectFusion lost track of 7 of 12 frames"), err
    assert "Traceback" not in "\n".join(err)
    assert not out.exists() or not any(out.iterdir())


def test_a_refused_trials_row_still_says_how_long_its_scan_was(monkeypatch) -> None:
    """A study's rows keep each trial's scan (``scan_frames``, ``scan_noise_scale``), the refused ones too: where the
    calibrator refuses is where a study asks whether the scan grew. A short scan (3 frames, 4 if its first frame is noisy)
    at 2.75 times the noise grows; the calibrator is made to refuse it; the row's figures are the capture's own."""
    import calib
    import sim.twin.run as twin_run
    from sim.sweeps.trial import run_trial

    seen = []
    real = twin_run._touch_and_capture

    def kept(*args, **kwargs):
        cell = real(*args, **kwargs)
        seen.append(cell.captures[0].stats)
        return cell

    def refuse(*args, **kwargs):
        raise calib.CalibrationError("refused on purpose")

    monkeypatch.setattr(twin_run, "_touch_and_capture", kept)
    monkeypatch.setattr(calib, "calibrate", refuse)
    cell = {"camera": "kinect360", "robot": "lrmate200id", "noise_scale": 2.75, "touch_sigma_mm": 0.05, "repeatability_sigma_mm": 0.01,
            "tcp_error_mm": 0.0, "frames": 3, "noisy_frames": 4}
    row = run_trial({"cell": cell, "trial": 0, "seed": 1, "vertex_ids": None})
    assert row["status"] == "refused: refused on purpose", row["status"]
    (stats,) = seen
    assert stats["noise_scale_estimated"] > ScanOptions().noisy_above and stats["frames"] == 4, stats
    assert row["scan_frames"] == 4 and row["scan_noise_scale"] == stats["noise_scale_estimated"], row


def test_a_programming_error_in_the_fusion_still_crashes(monkeypatch) -> None:
    import sim.sensors.fusion as fusion
    from sim.sweeps.trial import run_trial

    def broken(*args, **kwargs):
        raise TypeError("a bug")

    monkeypatch.setattr(fusion, "fuse_depth_frames", broken)
    cell = {"camera": "kinect360", "robot": "lrmate200id", "noise_scale": 1.0, "touch_sigma_mm": 0.05, "repeatability_sigma_mm": 0.01,
            "tcp_error_mm": 0.0}
    with pytest.raises(TypeError, match="a bug"):
        run_trial({"cell": cell, "trial": 0, "seed": 1, "vertex_ids": None})


def test_tracking_lost_names_the_frames_in_one_line() -> None:
    error = TrackingLostError([(1, "ICP fitness 0.012 with 1797 pairs; needed 0.05 and 100"), (2, "no valid depth"), (3, "no valid depth")], 5, 0.5)
    assert str(error) == ("KinectFusion lost track of 3 of 5 frames, more than the 50% a scan may drop (frame 1: ICP fitness 0.012 with "
                          "1797 pairs; needed 0.05 and 100; frame 2: no valid depth; ...)")


def test_a_bare_value_error_is_a_bug_not_bad_input(monkeypatch, tmp_path: Path) -> None:
    """numpy raises ValueError for a shape mismatch: in a trial and on the command line it must crash, not refuse."""
    import sim.sweeps.trial as trial_module
    import sim.twin.run as run
    from sim.cli import main

    def broken(*args, **kwargs):
        raise ValueError("operands could not be broadcast together with shapes (3,) (4,)")

    monkeypatch.setattr(run, "_touch_and_capture", broken)
    cell = {"camera": "zivid-one-plus-m", "robot": "lrmate200id", "noise_scale": 1.0, "touch_sigma_mm": 0.05, "repeatability_sigma_mm": 0.01,
            "tcp_error_mm": 0.0}
    with pytest.raises(ValueError, match="broadcast"):
        trial_module.run_trial({"cell": cell, "trial": 0, "seed": 1, "vertex_ids": None})
    with pytest.raises(ValueError, match="broadcast"):
        main(["demo", "--out", str(tmp_path / "demo")])
    # The twin's own checks of a setting are calib.InputError, a ValueError that the command line does refuse in one line.
    assert main(["sweep", "--camera", "nope", "--out", str(tmp_path / "sweep")]) == 2
