"""The structured-light sensor model itself: quantisation, shadows, noise, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from calib import o3d
from sim.sensors.camera import PROFILES, CameraIntrinsics
from sim.sensors.structured_light import draw_capture, sense_frame

KINECT = PROFILES["kinect360"]
ZIVID = PROFILES["zivid-one-plus-m"]
#: The quantisation step and the noise must match the model within this relative tolerance.
RTOL = 0.10
#: A count of independent Bernoulli pixels must lie within this many standard deviations of its mean
#: (two-sided normal tail 6e-5 per check).
K_BINOMIAL = 4.0


class _World:
    """A tiny ray-castable world in the camera optical frame (x right, y down, z forward): meshes, body ids by order."""

    def __init__(self, meshes):
        self.rc = o3d.t.geometry.RaycastingScene()
        for m in meshes:
            self.rc.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(m))

    def cast(self, origins, directions):
        rays = np.concatenate([np.asarray(origins, np.float32), np.asarray(directions, np.float32)], axis=1)
        ans = self.rc.cast_rays(o3d.core.Tensor(rays))
        t = ans["t_hit"].numpy().astype(float)
        ids = ans["geometry_ids"].numpy().astype(np.int64)
        return t, ans["primitive_normals"].numpy().astype(float), np.where(np.isfinite(t), ids, -1)


def _wall(z_m: float, half_m: float = 2.0, tilt_deg: float = 0.0):
    """A square facing the camera (normal -z) at depth z, optionally tilted about the y axis."""
    m = o3d.geometry.TriangleMesh.create_box(2 * half_m, 2 * half_m, 0.001)
    m.translate((-half_m, -half_m, 0.0))
    m.rotate(o3d.geometry.get_rotation_matrix_from_xyz((0.0, np.radians(tilt_deg), 0.0)), center=(0, 0, 0))
    m.translate((0.0, 0.0, z_m))
    return m


def _box(center, size):
    m = o3d.geometry.TriangleMesh.create_box(*size)
    m.translate(np.asarray(center) - np.asarray(size) / 2)
    return m


def _central(depth: np.ndarray, frac: float = 0.5) -> np.ndarray:
    h, w = depth.shape
    dh, dw = int(h * frac / 2), int(w * frac / 2)
    return depth[h // 2 - dh : h // 2 + dh, w // 2 - dw : w // 2 + dw]


def test_kinect_quantisation_step_matches_z2_over_8fb():
    z = 1.0
    frame = sense_frame(_World([_wall(z)]), KINECT.intrinsics, KINECT.sensor.random_only(), rng=np.random.default_rng(0))
    d = _central(frame.depth_m)
    levels = np.unique(d[d > 0])
    steps = np.diff(levels)
    expected = z**2 / (8 * KINECT.intrinsics.fx_px * KINECT.sensor.baseline_m)
    assert np.median(steps) == pytest.approx(expected, rel=RTOL)
    assert expected == pytest.approx(2.9e-3, rel=0.02)  # the 2.9 mm at 1 m


@pytest.mark.parametrize("profile", [KINECT, ZIVID], ids=lambda p: p.name)
@pytest.mark.parametrize("z", [0.9, 1.4])
def test_noise_on_a_flat_face_matches_the_formula(profile, z):
    model = profile.sensor.random_only()
    intr = profile.intrinsics
    small = CameraIntrinsics(min(intr.width_px, 640), min(intr.height_px, 480), intr.fx_px, intr.fy_px, min(intr.width_px, 640) / 2 - 0.5, min(intr.height_px, 480) / 2 - 0.5)
    frame = sense_frame(_World([_wall(z)]), small, model, rng=np.random.default_rng(1))
    d = _central(frame.depth_m)
    d = d[d > 0]
    step = model.quantisation_step_m(z, intr.fx_px)
    expected = np.sqrt(model.sigma_z_m(z) ** 2 + step**2 / 12)  # random noise plus uniform quantisation error
    assert np.std(d) == pytest.approx(expected, rel=RTOL)
    assert abs(np.mean(d) - z) < 4 * expected / np.sqrt(d.size) + step / 10


def test_zivid_precision_is_in_the_tenth_of_a_mm_class_and_grows_with_distance():
    s = ZIVID.sensor
    assert 0.05e-3 <= s.sigma_z_m(1.0) <= 0.2e-3
    assert s.sigma_z_m(1.5) > s.sigma_z_m(1.0)
    assert KINECT.sensor.sigma_z_m(1.0) / s.sigma_z_m(1.0) > 10


def test_shadows_fall_beside_edges_on_the_side_away_from_the_projector():
    # The projector is to the camera's left (-x), so a box in front of a wall casts its shadow to its right (+u).
    world = _World([_wall(1.2), _box((0.0, 0.0, 0.9), (0.12, 0.12, 0.12))])
    model = KINECT.sensor.without_noise()
    frame = sense_frame(world, KINECT.intrinsics, model, rng=np.random.default_rng(0))
    box = frame.body == 1
    shadow = frame.shadow
    assert shadow.sum() > 500  # the offset projector really shadows something
    rows = np.nonzero(shadow.any(axis=1) & box.any(axis=1))[0]
    right = 0
    total = 0
    for r in rows:
        us = np.nonzero(shadow[r])[0]
        ub = np.nonzero(box[r])[0]
        total += len(us)
        right += np.sum(us > ub.max())
    assert right / total > 0.95
    # the expected width: an occluding edge at z1 in front of a wall at z2 casts f b (1/z1 - 1/z2) pixels of shadow
    width = shadow[rows].sum(axis=1).mean()
    expected = KINECT.intrinsics.fx_px * model.baseline_m * (1 / 0.84 - 1 / 1.2)
    assert width == pytest.approx(expected, rel=0.2)


def test_grazing_surfaces_drop_out():
    model = KINECT.sensor.random_only()
    steep = sense_frame(_World([_wall(1.5, tilt_deg=84.0)]), KINECT.intrinsics, model, rng=np.random.default_rng(0))
    gentle = sense_frame(_World([_wall(1.5, tilt_deg=30.0)]), KINECT.intrinsics, model, rng=np.random.default_rng(0))
    # seen at 84 deg (within about +-28 deg across the image), a wall keeps almost no depth; at 30 deg it keeps it all
    assert (steep.depth_m > 0).sum() < 0.02 * (steep.ideal_depth_m > 0).sum()
    assert steep.grazing.sum() > 0.3 * (steep.ideal_depth_m > 0).sum()
    assert gentle.grazing.sum() == 0


def test_edges_lose_or_fly_pixels_within_the_window():
    world = _World([_wall(1.2), _box((0.0, 0.0, 0.9), (0.12, 0.12, 0.12))])
    frame = sense_frame(world, KINECT.intrinsics, KINECT.sensor, rng=np.random.default_rng(0), draw=None)
    # The README's Kinect edge model ("Sensor models"): within +-4 px of a depth jump of more than 10 mm
    # (or a border of lit surface), a pixel is lost with probability 60 % and flies with 25 %, both times
    # exp(-distance / 2 px). The jumps and distances are found here again with scipy, on the ideal depth.
    from scipy import ndimage

    window_px, jump_m, p_lost, p_flying, decay_px = 4, 0.010, 0.60, 0.25, 2.0
    valid = frame.ideal_depth_m > 0
    lit = valid & ~frame.shadow
    z_lit = np.where(lit, frame.ideal_depth_m, 0.0)
    spread = ndimage.maximum_filter(z_lit, size=3) - ndimage.minimum_filter(np.where(lit, z_lit, z_lit.max() + 1.0), size=3)
    jump = lit & ((spread > jump_m) | ~ndimage.binary_erosion(lit, border_value=1))
    dist_px = ndimage.distance_transform_edt(~jump)
    near = valid & (dist_px <= window_px)
    weight = np.exp(-dist_px / decay_px)
    can_fly = near & ~frame.shadow & ~frame.grazing  # a flying pixel that is lost otherwise is not reported
    assert jump.sum() > 500 and not (frame.edge_lost & ~near).any() and not (frame.flying & ~can_fly).any()

    def within_binomial(observed, p):
        """Each pixel an independent Bernoulli(p): the count within K_BINOMIAL of its sum's standard deviations."""
        mean, sd = np.sum(p), np.sqrt(np.sum(p * (1 - p)))
        assert abs(observed - mean) <= K_BINOMIAL * sd, f"{observed} against {mean:.1f} +- {K_BINOMIAL * sd:.1f}"

    within_binomial(frame.edge_lost[near].sum(), p_lost * weight[near])
    within_binomial(frame.flying[can_fly].sum(), p_flying * weight[can_fly])
    # on the jumps themselves, the stated rates exactly
    within_binomial(frame.edge_lost[jump].sum(), np.full(jump.sum(), p_lost))
    within_binomial(frame.flying[jump & can_fly].sum(), np.full((jump & can_fly).sum(), p_flying))
    # nothing is lost to edges far from any jump
    assert not _central(frame.edge_lost, 0.05).any()


@pytest.mark.parametrize("profile", [KINECT, ZIVID], ids=lambda p: p.name)
def test_same_seed_bit_identical_captures(profile):
    world = _World([_wall(1.2), _box((0.0, 0.0, 0.9), (0.12, 0.12, 0.12))])
    intr = CameraIntrinsics(320, 240, profile.intrinsics.fx_px / 2, profile.intrinsics.fy_px / 2, 159.5, 119.5)

    def shot(seed):
        rng = np.random.default_rng(seed)
        return sense_frame(world, intr, profile.sensor, rng=rng, draw=draw_capture(profile.sensor, rng)).depth_m

    a, b, c = shot(7), shot(7), shot(8)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_correlated_errors_move_a_plane_coherently():
    """The distortion field and pose error shift a whole face together, unlike pixel noise."""
    model = KINECT.sensor
    offsets = []
    for seed in range(6):
        rng = np.random.default_rng(seed)
        frame = sense_frame(_World([_wall(1.0)]), KINECT.intrinsics, model, rng=rng, draw=draw_capture(model, rng))
        d = _central(frame.depth_m, 0.2)
        offsets.append(np.mean(d[d > 0]))
    # the per-capture mean moves by far more than pixel noise averaged over the patch allows
    assert np.std(offsets) > 20 * model.sigma_z_m(1.0) / np.sqrt(d.size)


#: The profiles' values, as README.md's "Sensor models" table and the profiles typed them before they were built from
#: ``calib.cameras.CAMERA_MODELS``: (width, height, fx, fy, cx, cy), (min, max range m), depth scale m/count, fusion,
#: then the sensor model's fields.
PROFILE_VALUES = {
    "zivid-one-plus-m": ((1920, 1200, 2760.0, 2760.0, 959.5, 599.5), (0.6, 1.6), 1e-4, False, dict(
        baseline_m=0.135, disparity_step_px=1.0 / 256.0, sigma_a_m=0.06e-3, sigma_b_per_m=0.12e-3, z0_m=0.6, sigma_grazing_m=0.01e-3,
        lateral_sigma_px=0.15, edge_window_px=1, edge_jump_m=0.005, edge_drop_prob=0.4, edge_flying_prob=0.1, grazing_soft_deg=75.0,
        grazing_dropout_deg=85.0, distortion_sigma_px=(0.02, 0.01, 0.01, 0.005, 0.005, 0.005), pose_sigma_rad=0.05e-3, pose_sigma_m=0.03e-3,
        scale_sigma=60e-6, planarity_sigma_m=0.03e-3, frame_distortion_sigma_px=0.0)),
    "kinect360": ((640, 480, 575.8, 575.8, 314.5, 235.5), (0.8, 4.0), 1e-3, True, dict(
        baseline_m=0.075, disparity_step_px=1.0 / 8.0, sigma_a_m=1.2e-3, sigma_b_per_m=1.9e-3, z0_m=0.4, sigma_grazing_m=0.1e-3,
        lateral_sigma_px=0.8, edge_window_px=4, edge_jump_m=0.01, edge_drop_prob=0.6, edge_flying_prob=0.25, grazing_soft_deg=70.0,
        grazing_dropout_deg=80.0, distortion_sigma_px=(0.045, 0.03, 0.03, 0.015, 0.015, 0.015), pose_sigma_rad=0.6e-3, pose_sigma_m=0.4e-3,
        scale_sigma=0.0, planarity_sigma_m=0.0, frame_distortion_sigma_px=0.01)),
}


@pytest.mark.parametrize("name", sorted(PROFILE_VALUES))
def test_profiles_are_built_from_the_datasheet_table_with_their_values(name: str) -> None:
    """Each profile's datasheet facts are calib's table's (one source), and every value is the one the twin had typed."""
    import calib
    from sim.sensors.camera import get_profile

    profile, datasheet = get_profile(name), calib.camera_model(name)
    intrinsics, range_m, depth_scale_m, fusion, sensor = PROFILE_VALUES[name]
    assert profile.intrinsics is datasheet.intrinsics and profile.datasheet is datasheet
    i = profile.intrinsics
    assert (i.width_px, i.height_px, i.fx_px, i.fy_px, i.cx_px, i.cy_px) == intrinsics
    assert (profile.min_range_m, profile.max_range_m) == range_m == (datasheet.min_range_m, datasheet.max_range_m)
    assert (profile.depth_scale_m, profile.fusion) == (depth_scale_m, fusion) == (datasheet.depth_scale_m, datasheet.fusion)
    assert {k: getattr(profile.sensor, k) for k in sensor} == sensor
    assert list(PROFILES) == list(calib.CAMERA_MODELS)


@pytest.mark.parametrize("name", ["kinect360", "zivid-one-plus-m"])
def test_the_compiled_depth_model_is_the_numpy_form_to_the_bit(name: str) -> None:
    """``_sensor_kernels.depth_from_disparity`` against the numpy expressions it replaced, written out here with the
    model's own ``sigma_z_m`` (the one source of the axial noise): on random depths, incidences (misses, zeros and
    grazing angles among them), draws and a distortion field, every output is equal to the bit. A change to the noise
    formula in one place and not the other fails here."""
    from sim.sensors._sensor_kernels import depth_from_disparity
    from sim.sensors.structured_light import MAX_INCIDENCE_RAD

    model = PROFILES[name].sensor
    f, b = PROFILES[name].intrinsics.fx_px, model.baseline_m
    rng = np.random.default_rng(7)
    n = 20_000
    z = np.where(rng.random(n) < 0.1, 0.0, rng.uniform(0.3, 2.5, n))
    hit = rng.random(n) > 0.05
    incidence = np.arccos(np.clip(rng.uniform(-0.05, 1.0, n), 0.0, 1.0))
    uniform, normal, field = rng.random(n), rng.standard_normal(n), rng.normal(0.0, 0.3, n)
    for with_field in (False, True):
        ideal, valid, grazing, measured = depth_from_disparity(
            z, hit, incidence, z**1.5, uniform, normal, field, with_field, model.sigma_a_m, model.sigma_b_per_m, model.z0_m, model.sigma_grazing_m,
            f * b, f, b, model.grazing_soft_deg, max(model.grazing_dropout_deg - model.grazing_soft_deg, 1e-9), model.grazing_dropout_deg,
            MAX_INCIDENCE_RAD, model.disparity_step_px)
        # the numpy form (sim/sensors/structured_light.py before its loops were compiled)
        valid_np = hit & (z > 0)
        ideal_np = np.where(valid_np, z, 0.0)
        inc_deg = np.degrees(incidence)
        ramp = np.clip((inc_deg - model.grazing_soft_deg) / max(model.grazing_dropout_deg - model.grazing_soft_deg, 1e-9), 0.0, 1.0)
        grazing_np = valid_np & ((inc_deg >= model.grazing_dropout_deg) | (uniform < ramp))
        sigma_z = model.sigma_z_m(ideal_np, incidence)
        disparity = np.where(valid_np, f * b / np.where(valid_np, ideal_np, 1.0), 0.0)
        noise_px = normal * sigma_z * f * b / np.where(valid_np, ideal_np, 1.0) ** 2
        d = disparity + noise_px + (field if with_field else 0.0)
        if model.disparity_step_px > 0:
            d = np.round(d / model.disparity_step_px) * model.disparity_step_px
        measured_np = np.where(valid_np & (d > 0), f * b / np.where(d > 0, d, 1.0), 0.0)
        for got, expected in ((ideal, ideal_np), (valid, valid_np), (grazing, grazing_np), (measured, measured_np)):
            assert np.array_equal(got, expected)
        assert np.count_nonzero(measured) > n // 2 and np.count_nonzero(grazing) > 0
