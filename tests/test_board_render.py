"""A ChArUco board in the twin: its texture and frame, the scene with and without it, 2D images of both cameras'
colour sensors, and OpenCV's detection and PnP checked against the geometry the images were rendered from.

The truth is geometry (the board's corners projected with the true camera pose); the estimate is OpenCV's
detector on the rendered pixels. Corner errors are measured, not assumed; the pose check derives its bound from
them through the PnP's own linearisation.
"""

from __future__ import annotations

import contextlib

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import calib
from calib import InputError, invert_transform
from sim.cell.board import BoardPlacement, BoardSpec
from sim.cell.bullet import p
from sim.cell.geometry import urdf_collision_shapes, world_meshes
from sim.cell.scene import BACKGROUND_BOXES, Scene
from sim.peers.charuco import MIN_CORNERS, detect_board
from sim.sensors.camera import PROFILES
from sim.sensors.color import COLOR_CAMERAS, get_color_camera, render_intensity, subpixel_offsets
from sim.twin.images import albedo_by_body, board_texture, capture_image
from sim.twin.render import raycast_world
from sim.twin.views import default_cell

ZIVID, KINECT = "zivid-one-plus-m", "kinect360"
#: Where the board lies for each camera's test: the point of the table at this range from the 3D camera (metres)
#: and this bearing left of its optical axis (degrees, about the vertical), the board's x axis along the image's
#: x. Behind and beside the target at the LR Mate's capture joints; the fixture checks the board is clear of the
#: cell, each corner and the ring the detector looks at around it unoccluded, and the whole plate inside the
#: image. The Zivid's view is narrow (0.70 m x 0.43 m at 1 m): at 1.15 m the target hides one of the board's
#: markers from it (not a corner). The Kinect's view is the brief's "about 1.2 m" (1.20 m to the board's centre).
BOARD_VIEW = {"zivid-one-plus-m": (1.15, 7.0), "kinect360": (1.20, 10.0)}
#: The board must stay this far from the target, the background boxes and the robot (metres).
BOARD_CLEARANCE_M = 0.015
#: The detected corners lie within these of the corners' true projections (pixels). Measured (4 x 4 adaptive
#: supersampling): Zivid at 1.15 m noise-free RMS 0.064, max 0.095 (seeds 1-6 with noise: RMS 0.063-0.066, max
#: 0.086-0.101); Kinect at 1.20 m noise-free RMS 0.071, max 0.17, with noise (seeds 1-6) RMS 0.086-0.105, max
#: 0.15-0.22. What sets them: the supersampling locates an edge to 1/16 px (its corner bias measured below
#: 0.01 px; a regular 3 x 3 grid gave 0.1 px); the noise moves a Kinect corner by about
#: sigma_I / (|grad I| sqrt(n)) = 2.3 DN / (65 DN/px * 5) < 0.01 px; the rest is the detector's own (its
#: cornerSubPix window on a foreshortened, blurred X-junction with the marker's edge close by). The bounds leave
#: 1.5-2x room above the largest measured value.
ZIVID_RMS_PX, ZIVID_MAX_PX = 0.1, 0.2
KINECT_RMS_PX, KINECT_MAX_PX = 0.15, 0.4
#: The Kinect reads at least this many of the board's 15 corners at 1.2 m (measured: 15 of 15 noise-free and on 6 seeds).
KINECT_MIN_CORNERS = 13


def placement_in_view(world_from_camera: np.ndarray, range_m: float, bearing_deg: float, spec: BoardSpec) -> BoardPlacement:
    """The board's placement on the table at ``range_m`` from the camera, ``bearing_deg`` left of its optical axis."""
    origin = world_from_camera[:3, 3]
    forward = world_from_camera[:2, 2] / np.linalg.norm(world_from_camera[:2, 2])
    c, s = np.cos(np.radians(bearing_deg)), np.sin(np.radians(bearing_deg))
    direction = np.array([c * forward[0] - s * forward[1], s * forward[0] + c * forward[1]])
    horizontal_m = np.sqrt(range_m**2 - (origin[2] - spec.thickness_m) ** 2)
    centre = origin[:2] + horizontal_m * direction
    image_x = world_from_camera[:2, 0]
    return BoardPlacement((float(centre[0]), float(centre[1])), float(np.degrees(np.arctan2(image_x[1], image_x[0]))))


def project(camera_from_board: np.ndarray, points_board: np.ndarray, intrinsics) -> np.ndarray:
    """(N, 2) pixels: pinhole projection of board-frame points (metres)."""
    pc = points_board @ camera_from_board[:3, :3].T + camera_from_board[:3, 3]
    return np.stack([intrinsics.fx_px * pc[:, 0] / pc[:, 2] + intrinsics.cx_px, intrinsics.fy_px * pc[:, 1] / pc[:, 2] + intrinsics.cy_px], axis=1)


def board_clearance_m(scene: Scene) -> float:
    """Smallest distance from the board's plate to the target, the background boxes and the robot (pybullet)."""
    d = 1.0
    for other in (scene.target_id, *(b[3] for b in scene.static_boxes[1:]), scene.robot_id):
        pts = p.getClosestPoints(scene.board.body_id, other, 1.0, physicsClientId=scene.client)
        d = min([d, *(pt[8] for pt in pts)])
    return d


def corners_unoccluded(scene: Scene, world_from_color_camera: np.ndarray) -> bool:
    """Every inner corner, and a ring of radius 0.3 square around it (the detector's window), is seen on the board."""
    spec = scene.board.spec
    ring = 0.3 * spec.square_m * np.stack([np.cos(np.linspace(0, 2 * np.pi, 12, endpoint=False)), np.sin(np.linspace(0, 2 * np.pi, 12, endpoint=False))], axis=1)
    points_board = np.concatenate([spec.corners_board_m()] + [spec.corners_board_m() + np.c_[d[None], [[0.0]]] for d in ring])
    camera_from_world = invert_transform(world_from_color_camera)
    camera_from_board = camera_from_world @ scene.board.world_from_board
    points_camera = points_board @ camera_from_board[:3, :3].T + camera_from_board[:3, 3]
    t, _, body = raycast_world(scene, camera_from_world).cast(np.zeros_like(points_camera), points_camera)
    return bool(np.all(body == scene.board.body_id) and np.all(np.abs(t - 1.0) < 1e-5))


@pytest.fixture(scope="module")
def cell():
    robot, placement, q = default_cell("lrmate200id")
    return robot, calib.load_target(), placement, q


@pytest.fixture(scope="module")
def world_from_camera(cell) -> np.ndarray:
    robot, target, placement, q = cell
    with Scene(robot, target, placement) as bare:
        bare.set_joints(q)
        return bare.world_from_link("camera_optical")


@pytest.fixture(scope="module")
def scenes(cell, world_from_camera):
    """camera name -> the LR Mate cell with the default board where that camera's test views it."""
    robot, target, placement, q = cell
    spec = BoardSpec()
    ox, oy = spec.outline_m
    outline_board = np.array([[0, 0, 0], [ox, 0, 0], [ox, oy, 0], [0, oy, 0]]) - [spec.margin_m, spec.margin_m, 0]
    with contextlib.ExitStack() as stack:
        out = {}
        for name, (range_m, bearing_deg) in BOARD_VIEW.items():
            board_placement = placement_in_view(world_from_camera, range_m, bearing_deg, spec)
            scene = stack.enter_context(Scene(robot, target, placement, board=(spec, board_placement)))
            scene.set_joints(q)
            assert board_clearance_m(scene) > BOARD_CLEARANCE_M
            model = get_color_camera(name)
            world_from_color = world_from_camera @ model.depth_from_color
            assert corners_unoccluded(scene, world_from_color), name
            uv = project(invert_transform(world_from_color) @ scene.board.world_from_board, outline_board, model.intrinsics)
            assert np.all((uv > 10) & (uv < np.array([model.intrinsics.width_px, model.intrinsics.height_px]) - 10)), name
            out[name] = scene
        yield out


@pytest.fixture(scope="module")
def board_scene(scenes):
    return scenes[KINECT]


@pytest.fixture(scope="module")
def images(scenes, cell):
    q = cell[3]
    return {
        (ZIVID, "clean"): capture_image(scenes[ZIVID], ZIVID, q, rng=None, noise=False),
        (ZIVID, 1): capture_image(scenes[ZIVID], ZIVID, q, rng=np.random.default_rng(1)),
        (KINECT, "clean"): capture_image(scenes[KINECT], KINECT, q, rng=None, noise=False),
        **{(KINECT, seed): capture_image(scenes[KINECT], KINECT, q, rng=np.random.default_rng(seed)) for seed in (1, 2, 3)},
    }


def corner_errors_px(image, spec: BoardSpec):
    obs = detect_board(image.image, spec, image.intrinsics)
    assert obs is not None
    truth_px = project(image.camera_from_board, spec.corners_board_m()[obs.ids], image.intrinsics)
    return obs, obs.image_points_px - truth_px


# ------------------------------------------------------------------ OpenCV itself


def test_opencv_has_the_hand_eye_solvers_and_the_charuco_detector() -> None:
    # requirements.lock pins opencv-python-headless 4.14.0.94: the >= 4.7 aruco API and both hand-eye solvers.
    assert cv2.__version__.startswith("4.14.")
    # Each used on a problem whose answer is known: exact synthetic poses give the hand-eye transforms back, and a drawn
    # board gives every one of its inner corners back.
    rng = np.random.default_rng(0)

    def rigid() -> np.ndarray:
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = Rotation.from_rotvec(rng.normal(size=3)).as_matrix(), rng.normal(size=3) * 0.3
        return m

    gripper_from_camera, base_from_target = rigid(), rigid()
    base_from_gripper = [rigid() for _ in range(6)]
    camera_from_target = [invert_transform(b @ gripper_from_camera) @ base_from_target for b in base_from_gripper]
    r, t = cv2.calibrateHandEye([b[:3, :3] for b in base_from_gripper], [b[:3, 3] for b in base_from_gripper],
                                [c[:3, :3] for c in camera_from_target], [c[:3, 3] for c in camera_from_target], method=cv2.CALIB_HAND_EYE_TSAI)
    np.testing.assert_allclose(r, gripper_from_camera[:3, :3], atol=1e-6)
    np.testing.assert_allclose(t.ravel(), gripper_from_camera[:3, 3], atol=1e-6)
    world_from_base = rigid()  # the robot-world form: world_from_cam = world_from_base @ base_from_gripper @ gripper_from_camera
    cam_from_world = [invert_transform(world_from_base @ b @ gripper_from_camera) for b in base_from_gripper]
    gripper_from_base = [invert_transform(b) for b in base_from_gripper]
    r_bw, t_bw, r_gc, t_gc = cv2.calibrateRobotWorldHandEye([c[:3, :3] for c in cam_from_world], [c[:3, 3] for c in cam_from_world],
                                                            [g[:3, :3] for g in gripper_from_base], [g[:3, 3] for g in gripper_from_base])
    # OpenCV's names read "x2y" as the transform taking x's coordinates to y's: base2world is world_from_base, gripper2cam camera_from_gripper.
    np.testing.assert_allclose(r_bw, world_from_base[:3, :3], atol=1e-6)
    np.testing.assert_allclose(t_bw.ravel(), world_from_base[:3, 3], atol=1e-6)
    camera_from_gripper = invert_transform(gripper_from_camera)
    np.testing.assert_allclose(r_gc, camera_from_gripper[:3, :3], atol=1e-6)
    np.testing.assert_allclose(t_gc.ravel(), camera_from_gripper[:3, 3], atol=1e-6)
    board = cv2.aruco.CharucoBoard((5, 4), 0.04, 0.03, cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50))
    image = cv2.copyMakeBorder(board.generateImage((500, 400)), 40, 40, 40, 40, cv2.BORDER_CONSTANT, value=255)
    corners, ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(image)
    assert ids is not None and sorted(ids.ravel().tolist()) == list(range(4 * 3))  # (5 - 1) x (4 - 1) inner corners


# ------------------------------------------------------------------ the board


@pytest.mark.parametrize(("squares_y", "legacy"), [(4, False), (4, True), (5, False)])
def test_the_texture_is_the_board_opencv_defines(squares_y: int, legacy: bool) -> None:
    """Texture and corner ids agree with OpenCV's board, for both patterns of an even number of rows."""
    spec = BoardSpec(squares_y=squares_y, legacy_pattern=legacy)
    board = spec.cv_board()
    tpm = spec.exact_texels_per_m()
    texture = spec.texture()
    # Independently built: white margin, black squares where no marker is, each marker drawn at its object points.
    square_px, margin_px, marker_px = (round(v * tpm) for v in (spec.square_m, spec.margin_m, spec.marker_m))
    expected = np.full(texture.shape, 255, np.uint8)
    objects = np.array(board.getObjPoints(), float)
    with_marker = {(int(o[0, 0] // spec.square_m), int(o[0, 1] // spec.square_m)) for o in objects}
    for row in range(spec.squares_y):
        for col in range(spec.squares_x):
            if (col, row) not in with_marker:
                expected[margin_px + row * square_px: margin_px + (row + 1) * square_px, margin_px + col * square_px: margin_px + (col + 1) * square_px] = 0
    for corners, marker_id in zip(objects, np.ravel(board.getIds())):
        x0, y0 = (np.rint(corners[0, :2] * tpm).astype(int) + margin_px)
        expected[y0: y0 + marker_px, x0: x0 + marker_px] = cv2.aruco.generateImageMarker(board.getDictionary(), int(marker_id), marker_px, borderBits=1)
    assert np.array_equal(texture, expected)
    assert texture.shape == (round(spec.outline_m[1] * tpm), round(spec.outline_m[0] * tpm))
    # OpenCV's corners, in float32, are ours.
    assert np.allclose(board.getChessboardCorners(), spec.corners_board_m(), atol=1e-7, rtol=0)
    # The detector finds every corner of the flat texture where the texture frame puts it: texel (c, r) has its
    # centre at board ((c + 0.5)/t - margin, (r + 0.5)/t - margin).
    corners, ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(texture)
    assert len(ids) == len(spec.corners_board_m())
    at_px = (spec.corners_board_m()[ids.ravel(), :2] + spec.margin_m) * tpm - 0.5
    assert np.abs(corners.reshape(-1, 2) - at_px).max() < 1e-3


def test_the_board_frame_lies_printed_face_up_on_the_table() -> None:
    spec = BoardSpec()
    placement = BoardPlacement((0.8, -0.05), 30.0)
    world_from_board = placement.world_from_board(spec, 0.0)
    r = world_from_board[:3, :3]
    assert np.allclose(r.T @ r, np.eye(3)) and np.isclose(np.linalg.det(r), 1.0)
    assert np.allclose(r[:, 2], [0, 0, -1])  # z = x cross y points into the plate, down
    assert np.allclose(r[:, 0], [np.cos(np.radians(30)), np.sin(np.radians(30)), 0])
    # The origin is on the printed (top) face; the squares' centre is the placement's centre.
    centre_board = np.array([spec.squares_size_m[0] / 2, spec.squares_size_m[1] / 2, 0.0])
    assert np.allclose(world_from_board[:3, :3] @ centre_board + world_from_board[:3, 3], [0.8, -0.05, spec.thickness_m])
    world_from_plate = placement.world_from_plate(spec, 0.0)
    assert np.allclose(world_from_plate[:3, 3], [0.8, -0.05, spec.thickness_m / 2])


def test_board_spec_rejects_what_it_cannot_draw() -> None:
    with pytest.raises(InputError, match="smaller than square_m"):
        BoardSpec(marker_m=0.08)
    with pytest.raises(InputError, match="at least 2 x 3"):
        BoardSpec(squares_x=2, squares_y=2)
    with pytest.raises(InputError, match="unknown ArUco dictionary"):
        BoardSpec(dictionary="DICT_NOPE").cv_board()
    with pytest.raises(InputError, match="needs 55"):
        BoardSpec(dictionary="DICT_4X4_50", squares_x=11, squares_y=10).cv_board()  # 55 markers
    with pytest.raises(InputError, match="not a whole number of texels"):
        BoardSpec().texture(texels_per_m=300.0)
    with pytest.raises(InputError, match="pair"):
        Scene(None, None, board=(BoardSpec(),))


# ------------------------------------------------------------------ the scene


def test_a_scene_without_a_board_is_the_scene_it_was(cell, board_scene) -> None:
    robot, target, placement, q = cell
    with Scene(robot, target, placement) as bare:
        bare.set_joints(q)
        assert bare.board is None
        meshes = world_meshes(bare)
        assert len(meshes) == 1 + len(bare.static_boxes) + len(urdf_collision_shapes(str(robot.urdf_path)))
        assert len(bare.static_boxes) == 1 + len(BACKGROUND_BOXES)
        assert p.getNumBodies(physicsClientId=bare.client) == 2 + len(bare.static_boxes)
        with_board = world_meshes(board_scene)
        ids = (bare.table_id, bare.robot_id, bare.target_id, [b[3] for b in bare.static_boxes])
        assert ids == (board_scene.table_id, board_scene.robot_id, board_scene.target_id, [b[3] for b in board_scene.static_boxes])
    # The board adds exactly one mesh (after the static boxes); every other mesh is the same, bit for bit.
    board_mesh = [m for m in with_board if m[2] == board_scene.board.body_id]
    others = [m for m in with_board if m[2] != board_scene.board.body_id]
    assert len(board_mesh) == 1 and len(others) == len(meshes)
    for (v0, t0, b0), (v1, t1, b1) in zip(meshes, others):
        assert b0 == b1 and np.array_equal(v0, v1) and np.array_equal(t0, t1)


def test_the_plate_is_a_box_on_the_table_in_the_meshes_and_the_depth_capture(board_scene, cell) -> None:
    from sim.twin.capture import capture

    spec = board_scene.board.spec
    vertices_world, _, _ = next(m for m in world_meshes(board_scene) if m[2] == board_scene.board.body_id)
    assert np.allclose(np.sort(np.unique(np.round(vertices_world[:, 2], 12))), [0.0, spec.thickness_m])
    plate_from_world = invert_transform(board_scene.board.world_from_plate)
    local = vertices_world @ plate_from_world[:3, :3].T + plate_from_world[:3, 3]
    assert np.allclose(np.abs(local), [*np.array(spec.outline_m) / 2, spec.thickness_m / 2])
    # A Kinect single shot (structured light, with its noise) sees the plate's printed face where it lies.
    shot = capture(board_scene, PROFILES[KINECT], cell[3], rng=np.random.default_rng(5), fusion=False)
    on_board = (shot.body == board_scene.board.body_id) & (shot.depth_m > 0)
    assert on_board.sum() > 2000
    rays = (np.argwhere(on_board)[:, ::-1] - [PROFILES[KINECT].intrinsics.cx_px, PROFILES[KINECT].intrinsics.cy_px]) / PROFILES[KINECT].intrinsics.fx_px
    points_camera = np.c_[rays, np.ones(len(rays))] * shot.depth_m[on_board][:, None]
    z_world = points_camera @ shot.world_from_camera[2, :3] + shot.world_from_camera[2, 3]
    # Measured: median 4.6 mm for the 5 mm plate (the capture's correlated errors move it by about 1 mm); the table
    # top is 5 mm lower.
    assert abs(np.median(z_world) - spec.thickness_m) < 2e-3


# ------------------------------------------------------------------ the 2D cameras


def test_each_profile_has_its_colour_camera() -> None:
    assert set(COLOR_CAMERAS) == set(PROFILES)
    zivid = get_color_camera(ZIVID)
    assert zivid.intrinsics == PROFILES[ZIVID].intrinsics and np.array_equal(zivid.depth_from_color, np.eye(4))
    kinect = get_color_camera(KINECT)
    assert (kinect.intrinsics.width_px, kinect.intrinsics.height_px, kinect.intrinsics.fx_px, kinect.intrinsics.fy_px,
            kinect.intrinsics.cx_px, kinect.intrinsics.cy_px) == (640, 480, 525.0, 525.0, 319.5, 239.5)
    assert np.array_equal(kinect.depth_from_color, [[1, 0, 0, 0.025], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    with pytest.raises(InputError, match="unknown colour camera 'nope'; expected one of zivid-one-plus-m, kinect360"):
        get_color_camera("nope")


def test_the_image_is_taken_where_the_camera_is(images) -> None:
    kinect = images[(KINECT, 1)]
    depth_from_color = invert_transform(kinect.world_from_depth_camera) @ kinect.world_from_color_camera
    assert np.allclose(depth_from_color, get_color_camera(KINECT).depth_from_color, atol=1e-12)
    zivid = images[(ZIVID, 1)]
    assert np.array_equal(zivid.world_from_color_camera, zivid.world_from_depth_camera)
    assert zivid.image.shape == (1200, 1920) and zivid.image.dtype == np.uint8
    assert kinect.image.shape == (480, 640) and kinect.image.dtype == np.uint8
    # The board is at about 1.2 m from the Kinect's RGB camera.
    assert 1.1 < np.linalg.norm(kinect.camera_from_board[:3, :3] @ [0.21, 0.14, 0] + kinect.camera_from_board[:3, 3]) < 1.25


def test_the_image_can_be_taken_from_a_given_camera_pose(board_scene, cell) -> None:
    """A physical arm's camera pose (``world_from_camera``) replaces the scene's; the 2D camera follows it."""
    nominal = board_scene.world_from_link("camera_optical")
    shifted = nominal.copy()
    shifted[:3, 3] += [0.002, -0.001, 0.003]
    image = capture_image(board_scene, KINECT, cell[3], rng=None, noise=False, supersample=1, world_from_camera=shifted)
    assert np.array_equal(image.world_from_depth_camera, shifted)
    assert np.allclose(image.world_from_color_camera, shifted @ get_color_camera(KINECT).depth_from_color)
    with pytest.raises(InputError, match=r"world_from_camera must be a \(4, 4\) transform"):
        capture_image(board_scene, KINECT, cell[3], rng=None, noise=False, world_from_camera=np.eye(3))


def test_subpixel_samples_are_n_rooks_centred_on_the_pixel() -> None:
    for n in (1, 2, 3, 4, 5):
        offsets = subpixel_offsets(n)
        strata = (np.arange(n * n) + 0.5) / (n * n) - 0.5
        assert np.allclose(np.sort(offsets[:, 0]), strata) and np.allclose(np.sort(offsets[:, 1]), strata)
        assert np.allclose(offsets.mean(axis=0), 0.0, atol=1e-15)


def test_adaptive_supersampling_is_full_supersampling(board_scene, images) -> None:
    image = images[(KINECT, "clean")]
    model = get_color_camera(KINECT)
    full = render_intensity(world_meshes(board_scene), image.world_from_color_camera, model, rng=None, noise=False,
                            textures=(board_texture(board_scene),), albedo_by_body=albedo_by_body(board_scene), adaptive=False)
    diff = np.abs(full.astype(int) - image.image)
    assert diff.max() <= 1 and np.count_nonzero(diff) <= 1e-4 * diff.size  # a rounding flip here and there


def test_the_same_seed_gives_the_same_image(board_scene, cell, images) -> None:
    q = cell[3]
    again = capture_image(board_scene, KINECT, q, rng=np.random.default_rng(1))
    assert np.array_equal(again.image, images[(KINECT, 1)].image)
    assert not np.array_equal(images[(KINECT, 2)].image, images[(KINECT, 1)].image)
    assert not np.array_equal(images[(KINECT, "clean")].image, images[(KINECT, 1)].image)
    assert np.array_equal(capture_image(board_scene, KINECT, q, rng=None, noise=False).image, images[(KINECT, "clean")].image)
    # Noise off: the blur and the quantisation stay; the noise is what a seed changes, about 2-3 DN on the board.
    noise_dn = images[(KINECT, 1)].image.astype(float) - images[(KINECT, "clean")].image
    assert 1.0 < noise_dn.std() < 4.0


# ------------------------------------------------------------------ detection and PnP against the truth


def test_zivid_corners_are_at_their_true_projections(images) -> None:
    spec = BoardSpec()
    obs, errors = corner_errors_px(images[(ZIVID, "clean")], spec)
    # The target hides one of the 12 markers from the Zivid; the two corners it flanks are not returned (a ChArUco
    # corner needs both its markers), the other 13 are.
    assert obs.marker_count == 11 and obs.corner_count == 13
    norms = np.linalg.norm(errors, axis=1)
    assert np.sqrt(np.mean(norms**2)) < ZIVID_RMS_PX and norms.max() < ZIVID_MAX_PX


@pytest.mark.parametrize("key", ["clean", 1, 2, 3])
def test_kinect_corners_at_1_2_m_are_at_their_true_projections(images, key) -> None:
    spec = BoardSpec()
    obs, errors = corner_errors_px(images[(KINECT, key)], spec)
    assert obs.corner_count >= KINECT_MIN_CORNERS
    norms = np.linalg.norm(errors, axis=1)
    assert np.sqrt(np.mean(norms**2)) < KINECT_RMS_PX and norms.max() < KINECT_MAX_PX


def pose_error_response(camera_from_board: np.ndarray, points_board: np.ndarray, intrinsics) -> np.ndarray:
    """(6, 2N): the first-order change of the least-squares pose, (rotation vector, translation) of
    ``camera_from_board_estimate @ inv(camera_from_board)`` in metres and radians, per pixel of corner error."""
    h = 1e-7
    base = project(camera_from_board, points_board, intrinsics).ravel()
    jacobian = np.empty((len(base), 6))
    for k in range(6):
        delta = np.zeros(6)
        delta[k] = h
        perturb = np.eye(4)
        perturb[:3, :3] = Rotation.from_rotvec(delta[:3]).as_matrix()
        perturb[:3, 3] = delta[3:]
        jacobian[:, k] = (project(perturb @ camera_from_board, points_board, intrinsics).ravel() - base) / h
    return np.linalg.solve(jacobian.T @ jacobian, jacobian.T)


@pytest.mark.parametrize("key", [(ZIVID, "clean"), (ZIVID, 1), (KINECT, "clean"), (KINECT, 1), (KINECT, 2), (KINECT, 3)])
def test_pnp_gives_the_true_camera_from_board(images, key) -> None:
    """PnP's error is what its corners' errors make it, and within the worst case they allow.

    The least-squares pose moves, to first order, by ``A e`` (``A`` = (J^T J)^-1 J^T, e the corners' errors from
    their true projections), so its error is at most ||A|| ||e|| (operator norm). Measured: Zivid 0.005-0.007 deg
    and 0.05-0.07 mm (bounds 0.04 deg, 0.35 mm); Kinect 0.06-0.09 deg and 0.15-0.65 mm (bounds 0.21-0.32 deg,
    1.8-2.7 mm). The fixed limits in degrees and millimetres round the largest of those bounds up.
    """
    spec = BoardSpec()
    image = images[key]
    obs, errors = corner_errors_px(image, spec)
    truth = image.camera_from_board
    error = obs.camera_from_board @ invert_transform(truth)  # the estimate in the true frame: exp(delta)
    rotation_rad = Rotation.from_matrix(error[:3, :3]).as_rotvec()
    translation_m = obs.camera_from_board[:3, 3] - truth[:3, 3]
    response = pose_error_response(truth, spec.corners_board_m()[obs.ids], image.intrinsics)
    predicted = response @ errors.ravel()
    t = truth[:3, 3]
    # A perturbation exp(omega, v) moves the translation by omega x t + v.
    to_translation = np.c_[-np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]]), np.eye(3)]
    e_norm = np.linalg.norm(errors)
    rotation_bound_rad = np.linalg.norm(response[:3], 2) * e_norm
    translation_bound_m = np.linalg.norm(to_translation @ response, 2) * e_norm
    assert np.linalg.norm(rotation_rad) <= rotation_bound_rad
    assert np.linalg.norm(translation_m) <= translation_bound_m
    # ... and it is the linear response itself (second-order terms and LM's tolerance are far below 1 %).
    assert np.linalg.norm(rotation_rad - predicted[:3]) < 0.01 * rotation_bound_rad
    assert np.linalg.norm(translation_m - to_translation @ predicted) < 0.01 * translation_bound_m
    # In the units of the brief: degrees and millimetres.
    limits = {ZIVID: (0.05, 0.4), KINECT: (0.4, 3.0)}[key[0]]
    assert np.degrees(np.linalg.norm(rotation_rad)) < limits[0] and np.linalg.norm(translation_m) * 1e3 < limits[1]
    assert obs.reprojection_rms_px < np.sqrt(np.mean(np.sum(errors**2, axis=1))) + 1e-9  # PnP fits its corners better than the truth does


def test_no_board_no_observation(cell) -> None:
    robot, target, placement, q = cell
    with Scene(robot, target, placement) as bare:
        image = capture_image(bare, KINECT, q, rng=np.random.default_rng(0))
    assert image.board_body_id is None and image.world_from_board is None
    assert detect_board(image.image, BoardSpec(), image.intrinsics) is None
    with pytest.raises(InputError, match="no board"):
        _ = image.camera_from_board
    assert MIN_CORNERS == 6


def test_detect_board_rejects_an_image_it_cannot_read() -> None:
    intrinsics = get_color_camera(KINECT).intrinsics
    with pytest.raises(InputError, match="8-bit"):
        detect_board(np.zeros((480, 640)), BoardSpec(), intrinsics)
    with pytest.raises(InputError, match="the intrinsics are for 640x480"):
        detect_board(np.zeros((480, 641), np.uint8), BoardSpec(), intrinsics)
    with pytest.raises(InputError, match="min_corners"):
        detect_board(np.zeros((480, 640), np.uint8), BoardSpec(), intrinsics, min_corners=3)
