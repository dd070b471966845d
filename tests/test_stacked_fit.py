"""The forearm fit with each capture's own camera error (``calib.fit_with_capture_errors``, ``--stacked-fit gls``).

Checked against independent expectations: Kabsch where the model says the two coincide (no prior; one capture),
scipy's ``least_squares`` on the same objective written out as residuals, exact data, and a seeded Monte Carlo in
which per-capture errors drawn from the prior dominate.
"""

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

import calib
from calib import CapturePrior, InputError, fit_with_capture_errors, rigid_transform_kabsch

TARGET = calib.load_target()


def _pose(rng, angle_rad, shift_m):
    t = np.eye(4)
    t[:3, :3] = Rotation.from_rotvec(rng.normal(size=3) / np.sqrt(3) * angle_rad).as_matrix()
    t[:3, 3] = rng.normal(size=3) * shift_m
    return t


def _apply(t, p):
    return p @ t[:3, :3].T + t[:3, 3]


def _scene(rng, n_captures, prior, point_sigma_m):
    """Vertices seen from n_captures camera poses, each capture moved by its own error drawn from ``prior``."""
    mount_from_camera = _pose(rng, 2.0, 0.1)
    piece = TARGET.vertices_target - TARGET.vertices_target.mean(axis=0)
    v, m, cap = [], [], []
    for k in range(n_captures):
        # Where a J1-J3 move puts the piece in the camera's view: turned by up to ~15 deg, 0.15 m aside, 0.8-1.0 m away.
        camera_from_piece = _pose(rng, 0.25, 0.15)
        camera_from_piece[2, 3] += 0.9
        pts_camera = _apply(camera_from_piece, piece)
        pts_mount = _apply(mount_from_camera, pts_camera)
        c = pts_camera.mean(axis=0)
        omega = rng.normal(size=3) * prior.rotation_sigma_rad
        tau = rng.normal(size=3) * prior.translation_sigma_m
        s = rng.normal() * prior.scale_sigma
        seen = pts_camera + np.cross(omega, pts_camera) + tau + s * c + rng.normal(size=pts_camera.shape) * point_sigma_m
        v.append(seen)
        m.append(pts_mount)
        cap.append(np.full(len(seen), k))
    return mount_from_camera, np.concatenate(v), np.concatenate(m), np.concatenate(cap)


def _angle_deg(a, b):
    return float(np.degrees(Rotation.from_matrix(a[:3, :3].T @ b[:3, :3]).magnitude()))


PRIOR = CapturePrior(rotation_sigma_rad=0.6e-3, translation_sigma_m=1.0e-3, scale_sigma=300e-6)


def test_zero_prior_is_kabsch():
    truth, v, m, cap = _scene(np.random.default_rng(1), 4, PRIOR, 0.3e-3)
    fit, eta = fit_with_capture_errors(v, m, cap, CapturePrior(), 0.3e-3)
    np.testing.assert_allclose(fit, rigid_transform_kabsch(v, m), atol=1e-12)
    assert np.all(eta == 0)


def test_one_capture_is_its_own_kabsch():
    # One capture's rigid error (and its scale, a shift along its centroid in the prior's model) is a move of the fit.
    truth, v, m, cap = _scene(np.random.default_rng(2), 1, PRIOR, 0.3e-3)
    fit, _ = fit_with_capture_errors(v, m, cap, PRIOR, 0.3e-3)
    np.testing.assert_allclose(fit, rigid_transform_kabsch(v, m), atol=1e-10)


def test_exact_data_is_recovered_exactly():
    truth, v, m, cap = _scene(np.random.default_rng(3), 5, CapturePrior(), 0.0)
    fit, _ = fit_with_capture_errors(v, m, cap, PRIOR, 1e-9)
    np.testing.assert_allclose(fit, truth, atol=1e-12)


def test_matches_scipy_least_squares_on_the_written_out_objective():
    rng = np.random.default_rng(4)
    truth, v, m, cap = _scene(rng, 4, PRIOR, 0.3e-3)
    sigma = 0.3e-3
    fit, eta = fit_with_capture_errors(v, m, cap, PRIOR, sigma)
    sig = np.array([PRIOR.rotation_sigma_rad] * 3 + [PRIOR.translation_sigma_m] * 3 + [PRIOR.scale_sigma])
    labels = np.unique(cap)
    centroids = np.array([v[cap == k].mean(axis=0) for k in labels])

    def residuals(x):
        rot = Rotation.from_rotvec(x[:3]).as_matrix()
        out = []
        for j, k in enumerate(labels):
            e = x[6 + 7 * j: 13 + 7 * j]
            vk = v[cap == k]
            # the capture's points with its error (omega x v + tau + s c) taken off
            corrected = vk - np.cross(e[:3], vk) - e[3:6] - e[6] * centroids[j]
            out.append(((m[cap == k] - (corrected @ rot.T + x[3:6])) / sigma).ravel())
            out.append(e / sig)
        return np.concatenate(out)

    x0 = np.concatenate([Rotation.from_matrix(truth[:3, :3]).as_rotvec(), truth[:3, 3], np.zeros(7 * len(labels))])
    ref = least_squares(residuals, x0, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    np.testing.assert_allclose(fit[:3, :3], Rotation.from_rotvec(ref.x[:3]).as_matrix(), atol=1e-9)
    np.testing.assert_allclose(fit[:3, 3], ref.x[3:6], atol=1e-9)
    np.testing.assert_allclose(eta / sig, ref.x[6:].reshape(-1, 7) / sig, atol=1e-6)  # each error in units of its prior sigma


def test_beats_kabsch_when_per_capture_errors_dominate():
    """200 seeded cells of 4 captures with per-capture errors drawn from the prior and small point noise: Kabsch reads the
    captures' disagreement as the camera's rotation, the fit that knows the prior does not."""
    rng = np.random.default_rng(5)
    kabsch, gls = [], []
    for _ in range(200):
        truth, v, m, cap = _scene(rng, 4, PRIOR, 0.1e-3)
        kabsch.append(_angle_deg(rigid_transform_kabsch(v, m), truth))
        gls.append(_angle_deg(fit_with_capture_errors(v, m, cap, PRIOR, 0.1e-3)[0], truth))
    kabsch, gls = np.sqrt(np.mean(np.square(kabsch))), np.sqrt(np.mean(np.square(gls)))
    assert gls < 0.5 * kabsch, (gls, kabsch)


def test_bad_input():
    truth, v, m, cap = _scene(np.random.default_rng(6), 2, PRIOR, 0.3e-3)
    with pytest.raises(InputError, match="sigma_m"):
        fit_with_capture_errors(v, m, cap, PRIOR, 0.0)
    with pytest.raises(InputError, match="expected"):
        fit_with_capture_errors(v[:-1], m, cap, PRIOR, 1e-3)
    with pytest.raises(InputError, match="stacked fit"):
        calib.calibrate_mounted(m[:15], [{}], [np.eye(4)], target=TARGET, options=calib.SolveOptions(stacked_fit="median"))
