"""``calib.norm_quantile_m``: the quantile of |d|, d ~ N(b, C), against quantiles of sampled d (an independent check).

The bound of a calibration with a measured, uncorrected scale is the quantile of |b + e| (b the scale's known shift);
it must hold at its level, not above it as |b| + the quantile of |e| did.
"""
import numpy as np
import pytest

from scipy import stats

from calib.solve import norm_quantile_m

SAMPLES = 400_000


def _cases():
    rng = np.random.default_rng(20261224)
    for k in range(12):
        a = rng.normal(size=(3, 3)) * rng.uniform(0.1, 1.0, size=3)  # anisotropic, up to nearly rank one
        cov = a @ a.T
        scale = np.sqrt(np.trace(cov))
        for shift in (0.0, 0.5, 2.0, 6.0):
            yield k, cov, rng.normal(size=3) / np.sqrt(3) * shift * scale


#: Relative tolerance per level: Liu, Tang and Zhang's four-cumulant match is close in the tail, where bounds are read,
#: and a few per cent off at the median of a nearly one-dimensional, shifted form (measured here: 3.8 % at worst).
TOLERANCE = {0.5: 0.05, 0.9: 0.02, 0.95: 0.015, 0.99: 0.015}


@pytest.mark.parametrize("level", list(TOLERANCE))
def test_the_quantile_matches_sampled_quantiles_with_and_without_a_known_shift(level: float) -> None:
    rng = np.random.default_rng(7)
    z = float(stats.norm.ppf(level))
    worst = 0.0
    for _, cov, b in _cases():
        d = rng.multivariate_normal(b, cov, size=SAMPLES)
        sampled = float(np.quantile(np.linalg.norm(d, axis=1), level))
        worst = max(worst, abs(norm_quantile_m(cov, z=z, mean=b) / sampled - 1.0))
    assert worst < TOLERANCE[level], worst


def test_a_known_shift_is_tighter_than_adding_it_and_never_below_it() -> None:
    for _, cov, b in _cases():
        q0 = norm_quantile_m(cov)
        q = norm_quantile_m(cov, mean=b)
        assert np.linalg.norm(b) - 1e-12 <= q <= q0 + np.linalg.norm(b) + 1e-12
    assert norm_quantile_m(np.zeros((3, 3)), mean=np.array([3e-3, 4e-3, 0.0])) == pytest.approx(5e-3)
    assert norm_quantile_m(np.zeros((3, 3))) == 0.0


def test_the_total_rotation_covariance_adds_the_cameras_per_capture_rotation() -> None:
    """The residuals' rotation covariance cannot hold the camera frame's own turn, which is common to every vertex of a
    capture: the total adds the prior's sigma squared about every axis (what ``calib.check_drift``'s rotation bound uses),
    and nothing else when there is no model fit."""
    import calib
    from calib import CapturePrior

    target = calib.load_target()
    v = target.vertices_target + np.array([0.02, -0.01, 0.9])
    residuals = np.random.default_rng(3).standard_normal(v.shape) * 1e-4
    plain = calib.estimate_uncertainty(np.eye(4), v, residuals)
    turned = calib.estimate_uncertainty(np.eye(4), v, residuals, prior=CapturePrior(rotation_sigma_rad=6e-4))
    np.testing.assert_allclose(plain.cov_rotation_total_rad2, plain.cov_rotation_rad2, atol=0)
    np.testing.assert_allclose(turned.cov_rotation_rad2, plain.cov_rotation_rad2, atol=0)  # the residuals' own part is the same
    np.testing.assert_allclose(turned.cov_rotation_total_rad2 - turned.cov_rotation_rad2, 3.6e-7 * np.eye(3), rtol=1e-12, atol=1e-20)
    assert turned.as_dict()["rotation_covariance_total_rad2"] == turned.cov_rotation_total_rad2.tolist()
