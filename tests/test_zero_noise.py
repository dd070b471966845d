"""At zero noise, every estimator and every stacked fit recovers the transform to numerical precision, and nothing raises.

Noise-free data are the easiest case there is, yet ``cubecal study peers --quick --no-noise`` died in the GLS fit
(``fit_with_capture_errors``: Gauss-Newton did not converge in 50 iterations; issue 26, item 6). Its noise-free
captures agree to about 1e-11 m, not to the last bit, and the point sigma is the floor (1e-9 m), tiny against the
Kinect's per-capture prior: along the moves of X that every capture's error undoes only the prior and the
second-order terms Gauss-Newton drops hold the fit, so it crept (steps shrinking by 0.85 a step) and, with a wider prior,
bounced. The suite had only bit-exact noise-free data (converged at the first step) and noisy GLS twins.

Expectations: the transform the data were made with (tolerances ``ATOL_M``, ``ATOL_RAD``), and for the fit's
creeping case the minimum scipy's ``least_squares`` finds on the objective written out (``tests/test_stacked_fit.py``).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

import calib
from calib import CapturePrior, apply_transform, fit_with_capture_errors, invert_transform, transform_from_rt
from _synthetic import synthetic_capture, synthetic_target_from_camera
from test_mounted import cell
from test_stacked_fit import PRIOR, _scene

TARGET = calib.load_target()
#: Numerical precision of a recovered transform: metres (translation) and radians (rotation).
ATOL_M = 1e-9
ATOL_RAD = 1e-9
#: The relative precision of the fit's objective on captures that agree to 1e-11 m (its rounding is about 2e-5 of it).
OBJECTIVE_RTOL = 1e-4
#: The Kinect 360's per-capture prior at 1 m, about (the profile's, as the peers study's crash had it).
KINECT_PRIOR = CapturePrior(rotation_sigma_rad=6e-4, translation_sigma_m=6.3e-4)
PRIORS = {"all": PRIOR, "rotation": CapturePrior(rotation_sigma_rad=1e-3), "translation": CapturePrior(translation_sigma_m=1e-3),
          "scale": CapturePrior(scale_sigma=3e-4), "zero": CapturePrior(), "wide": CapturePrior(1e-2, 1e-2, 1e-2)}


def _errors(estimate: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """(rotation angle rad, translation m) of ``inv(truth) @ estimate``."""
    d = invert_transform(truth) @ estimate
    return float(Rotation.from_matrix(d[:3, :3]).magnitude()), float(np.linalg.norm(estimate[:3, 3] - truth[:3, 3]))


@pytest.mark.parametrize("prior", list(PRIORS), ids=list(PRIORS))
@pytest.mark.parametrize("sigma_m", [1e-3, 1e-9, 1e-13, 5e-324], ids=["1mm", "floor", "tiny", "subnormal"])
@pytest.mark.parametrize("k", [1, 5])
def test_fit_with_capture_errors_at_zero_residual(prior: str, sigma_m: float, k: int) -> None:
    # Exact data: no point noise, no per-capture error. Before the fix, sigmas of 1e-13 and 1e-15 raised (the whitened
    # system's rounding dominated its steps) and the subnormal one overflowed in 1 / sigma.
    truth, v, m, cap = _scene(np.random.default_rng(30 + k), k, CapturePrior(), 0.0)
    fit, eta = fit_with_capture_errors(v, m, cap, PRIORS[prior], sigma_m)
    rot, tr = _errors(fit, truth)
    assert rot < ATOL_RAD and tr < ATOL_M, (rot, tr)
    assert np.all(np.isfinite(eta)) and np.max(np.abs(eta)) < ATOL_RAD, eta  # no capture error where there is none


def _objective(v, m, cap, prior, sigma_m, fit, eta):
    """The fit's objective written out (``fit_with_capture_errors``' docstring)."""
    sig = np.array([prior.rotation_sigma_rad] * 3 + [prior.translation_sigma_m] * 3 + [prior.scale_sigma])
    free = sig > 0
    total = 0.0
    for j, label in enumerate(np.unique(cap)):
        vk, e = v[cap == label], eta[j]
        corrected = vk - np.cross(e[:3], vk) - e[3:6] - e[6] * vk.mean(axis=0)
        total += np.sum((m[cap == label] - (corrected @ fit[:3, :3].T + fit[:3, 3])) ** 2) / sigma_m**2 + np.sum((e[free] / sig[free]) ** 2)
    return total


#: What the peers study's noise-free Kinect captures looked like: each capture off by ~6e-8 m and rad as a whole (the
#: GLS fit takes it for a per-capture error), 3e-11 m left after that; the point sigma the floor's 1e-9 m.
TWIN_CAPTURE_ERROR = KINECT_PRIOR.scaled(1e-4)
TWIN_POINT_M = 3e-11


@pytest.mark.parametrize("widen", [1.0, 3.0])
def test_the_crash_case_numerically_noise_free_captures_under_a_wide_prior(widen: float) -> None:
    """The peers study's crash at the fit's level: captures that agree to 1e-7 m and, after their own errors, to 3e-11 m,
    the floor's sigma, the Kinect's prior (Gauss-Newton crept) and 3 x it (it bounced). Before the fix: RuntimeError."""
    prior = KINECT_PRIOR.scaled(widen)
    truth, v, m, cap = _scene(np.random.default_rng(41), 4, TWIN_CAPTURE_ERROR, TWIN_POINT_M)
    fit, eta = fit_with_capture_errors(v, m, cap, prior, 1e-9)
    rot, tr = _errors(fit, truth)
    # Along the moves every capture's error undoes, the objective is flat to its rounding: the fit may sit anywhere there
    # within what the data fix (0.1 mrad, 10 um: far inside any noise, far outside rounding; measured 2e-5 rad at 3 x).
    assert rot < 1e-4 and tr < 1e-5, (rot, tr)
    # ... and it is a minimum: no lower than scipy's from the truth, on the objective written out.
    sig = np.array([prior.rotation_sigma_rad] * 3 + [prior.translation_sigma_m] * 3 + [prior.scale_sigma])
    free = sig > 0
    labels = np.unique(cap)

    def residuals(x):
        rotation = Rotation.from_rotvec(x[:3]).as_matrix() @ truth[:3, :3]
        out = []
        for j, label in enumerate(labels):
            e = np.zeros(7)
            e[free] = x[6 + j * free.sum(): 6 + (j + 1) * free.sum()]
            vk = v[cap == label]
            corrected = vk - np.cross(e[:3], vk) - e[3:6] - e[6] * vk.mean(axis=0)
            out += [((m[cap == label] - (corrected @ rotation.T + truth[:3, 3] + x[3:6])) / 1e-9).ravel(), e[free] / sig[free]]
        return np.concatenate(out)

    ref = least_squares(residuals, np.zeros(6 + len(labels) * free.sum()), method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    # (to the objective's own rounding: eps x 1 m against 1e-11 m residuals is 2e-5 of it)
    objective = _objective(v, m, cap, prior, 1e-9, fit, eta)
    assert objective <= 2 * ref.cost * (1 + OBJECTIVE_RTOL), (objective, 2 * ref.cost)


def _mounted_cell(k: int, seed: int):
    """K noise-free synthetic clouds of the target from views a few degrees apart, at known base_from_mount, and the truth."""
    rng = np.random.default_rng(seed)
    touched, _, _ = synthetic_capture(TARGET, np.random.default_rng(seed))
    mount_from_camera = transform_from_rt(Rotation.from_rotvec(rng.normal(size=3) * 0.8).as_matrix(), rng.normal(size=3) * 0.1)
    base_from_target = transform_from_rt(Rotation.from_euler("z", 30.0, degrees=True).as_matrix(), [0.55, -0.10, 0.20])
    clouds, poses = [], []
    for j in range(k):
        # Each view turned about the piece's centre by up to ~4 deg: every +x, +y, +z face stays in sight.
        lo, hi = TARGET.bounds_m()
        turn = transform_from_rt(Rotation.from_rotvec(rng.normal(size=3) * 0.04 * (j > 0)).as_matrix(), np.zeros(3))
        centre = transform_from_rt(np.eye(3), (lo + hi) / 2)
        target_from_camera = centre @ turn @ invert_transform(centre) @ synthetic_target_from_camera(TARGET)
        _, cloud_camera, base_from_camera = synthetic_capture(TARGET, np.random.default_rng(seed + 100 + j))
        cloud_target = apply_transform(invert_transform(base_from_target) @ base_from_camera, cloud_camera)
        clouds.append(apply_transform(invert_transform(target_from_camera), cloud_target)[::2])  # 750 points a face: faster, still exact
        poses.append(base_from_target @ target_from_camera @ invert_transform(mount_from_camera))
    return touched, clouds, np.array(poses), mount_from_camera


def test_calibrate_mounted_gls_on_numerically_noise_free_captures() -> None:
    """The same at the level the crash happened (``calibrate_mounted`` with ``stacked_fit="gls"``, as ``run_twin`` calls it)."""
    rng = np.random.default_rng(5)
    touched, located, poses, truth = cell(rng, 4)
    for k, loc in enumerate(located):  # each capture off as a whole by its own tiny error, and by 3e-11 m noise
        error = transform_from_rt(Rotation.from_rotvec(rng.normal(size=3) * 6e-8).as_matrix(), rng.normal(size=3) * 6e-8)
        located[k] = dataclasses.replace(loc, vertices_camera=apply_transform(error, loc.vertices_camera) + rng.normal(size=loc.vertices_camera.shape) * TWIN_POINT_M)
    options = calib.SolveOptions(stacked_fit="gls", capture_prior=KINECT_PRIOR)
    mc = calib.calibrate_mounted(touched, located, poses, target=TARGET, options=options)
    rot, tr = _errors(mc.mount_from_camera, truth)
    assert mc.n_used == 4 and rot < 1e-5 and tr < 1e-5, (mc.n_used, rot, tr)


@pytest.fixture(scope="module")
def located_by_estimator():
    """The clouds of a 3-capture noise-free cell, located once per estimator."""
    touched, clouds, poses, truth = _mounted_cell(3, 7)
    out = {}
    for estimator in calib.ESTIMATORS:
        out[estimator] = [calib.locate_vertices(c, target=TARGET, rng=np.random.default_rng(j), estimator=estimator) for j, c in enumerate(clouds)]
    return touched, out, poses, truth


@pytest.mark.parametrize("fit", calib.STACKED_FITS)
@pytest.mark.parametrize("estimator", calib.ESTIMATORS)
@pytest.mark.parametrize("k", [1, 3])
def test_every_estimator_and_stacked_fit_recovers_the_mount_at_zero_noise(located_by_estimator, estimator: str, fit: str, k: int) -> None:
    touched, located, poses, truth = located_by_estimator
    options = calib.SolveOptions(estimator=estimator, stacked_fit=fit, capture_prior=KINECT_PRIOR)
    mc = calib.calibrate_mounted(touched, located[estimator][:k], poses[:k], target=TARGET, options=options)
    assert mc.n_used == k
    rot, tr = _errors(mc.mount_from_camera, truth)
    assert rot < ATOL_RAD and tr < ATOL_M, (rot, tr)


@pytest.mark.parametrize("estimator", calib.ESTIMATORS)
def test_every_estimator_recovers_a_single_capture_at_zero_noise(estimator: str) -> None:
    touched, cloud, base_from_camera = synthetic_capture(TARGET, np.random.default_rng(3))
    result = calib.calibrate(touched, cloud, rng=np.random.default_rng(0), target=TARGET, options=calib.SolveOptions(estimator=estimator))
    rot, tr = _errors(result.base_from_camera, base_from_camera)
    assert rot < ATOL_RAD and tr < ATOL_M, (rot, tr)
