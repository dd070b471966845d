"""Rerun recording of a twin run, laid out to teach the method step by step.

The recording carries its own layout (a Rerun blueprint, :func:`blueprint`) and a ``step`` timeline that walks
through the paper's method in order (:data:`METHOD_STEPS`); the text panel (``explain``) says at every step what
happens and why.

1. **touch**: the tool tip touches the vertices one by one (``world/touched`` grows, the arm moves);
2. **capture**: the arm takes the capture pose, the camera's depth image and cloud appear;
3. **faces**: RANSAC's planes, one face per step, each face's inliers in its own colour;
4. **vertices**: each vertex from its three faces, one per step;
5. **kabsch**: the estimated camera frame, the seen vertices mapped to the base frame and the residuals;
6. **truth**: the estimate against the twin's truth, here and at the other poses.

Entities (world frame = robot base_link, z up; the camera entity uses the optical frame, x right, y down, z forward):

- ``explain``: the current step's text (Markdown)
- ``world/table``, ``world/target`` (mesh), ``world/target/vertices_true``
- ``world/robot/<link>``: link frames on the ``step`` timeline, with their collision shapes
- ``world/touched``: the touched points (as reported), growing along ``step``
- ``world/camera_true`` (frame, pinhole, ``image/depth``), ``world/camera_true/cloud``
- ``world/camera_true/planes/<face>``: each detected face's inliers in its colour
- ``world/camera_true/vertices_detected``: the vertices found in the cloud (camera frame), growing along ``step``
- ``world/camera_estimated``: the calibrated camera frame; ``world/vertices_estimated``: the seen vertices through it
- ``world/vertex_errors_x100``: touched point -> estimated point, magnified 100 times
- ``residuals/faces/<face>``: each face's plane-fit RMS (mm) at its step; ``residuals/per_vertex/kabsch_mm`` and
  ``residuals/per_vertex/true_error_mm``: per vertex, the fit's residual and the estimate's true error (bar charts)
- ``world/captures/<k>``, ``world/unseen_poses/<k>`` (several captures): true and estimated camera frames at other poses
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from calib import apply_transform

from ..cell.geometry import primitive_mesh, urdf_collision_shapes
from .summary import estimated_base_from_camera, run_vertex_errors

__all__ = ["record_twin", "blueprint", "METHOD_STEPS", "VIEW_NAMES", "MAX_LOGGED_POINTS"]

#: Clouds are subsampled to this many points in the recording (the PLY keeps them all).
MAX_LOGGED_POINTS = 300_000

#: The method's steps, in order: (key, title). The ``explain`` text of every step starts with "Step k of 6: title".
METHOD_STEPS = (
    ("touch", "Touch the vertices"),
    ("capture", "Capture the piece"),
    ("faces", "Find the faces (RANSAC)"),
    ("vertices", "The vertices from the faces"),
    ("kabsch", "Kabsch: the camera's pose"),
    ("truth", "Compare with the truth"),
)

#: The blueprint's views: name -> (kind, origin).
VIEW_NAMES = {
    "The cell": ("3D", "/world"),
    "The cloud and its faces (camera frame)": ("3D", "/world/camera_true"),
    "What happens now": ("TextDocument", "/explain"),
    "Depth image": ("2D", "/world/camera_true/image"),
    "Residuals per vertex (mm)": ("BarChart", "/residuals/per_vertex"),
    "Face fits: RMS off the plane (mm)": ("TimeSeries", "/residuals/faces"),
}

_PALETTE = np.array(
    [[230, 25, 75], [60, 180, 75], [255, 225, 25], [0, 130, 200], [245, 130, 48], [145, 30, 180], [70, 240, 240], [240, 50, 230], [210, 245, 60], [250, 190, 212], [0, 128, 128], [220, 190, 255]],
    np.uint8,
)


def blueprint():
    """The layout the recording opens on: the cell and the cloud on the left; the step's text, the depth image and the
    residuals on the right; the time panel on the ``step`` timeline."""
    import rerun.blueprint as rrb

    names = list(VIEW_NAMES)
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(name=names[0], origin="/world"),
                rrb.Spatial3DView(name=names[1], origin="/world/camera_true",
                                  contents=["$origin/cloud", "$origin/planes/**", "$origin/vertices_detected"]),
                row_shares=[3, 2],
            ),
            rrb.Vertical(
                rrb.TextDocumentView(name=names[2], origin="/explain"),
                rrb.Spatial2DView(name=names[3], origin="/world/camera_true/image"),
                rrb.Horizontal(rrb.BarChartView(name=names[4], origin="/residuals/per_vertex"),
                               rrb.TimeSeriesView(name=names[5], origin="/residuals/faces")),
                row_shares=[2, 2, 2],
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="step", state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


def _transform(rr, m: np.ndarray):
    return rr.Transform3D(translation=m[:3, 3], mat3x3=m[:3, :3])


def _mm(p: np.ndarray) -> str:
    return "(" + ", ".join(f"{v * 1e3:.1f}" for v in p) + ") mm"


class _Explainer:
    """Logs the ``explain`` text: each step's heading and lines."""

    def __init__(self, rec, rr):
        self.rec, self.rr = rec, rr

    def __call__(self, key: str, body: str) -> None:
        k = [s[0] for s in METHOD_STEPS].index(key)
        heading = f"## Step {k + 1} of {len(METHOD_STEPS)}: {METHOD_STEPS[k][1]}"
        self.rec.log("explain", self.rr.TextDocument(f"{heading}\n\n{body}", media_type=self.rr.MediaType.MARKDOWN))


def record_twin(path: str | Path, *, scene, result, trajectory_stride: int = 4, max_points: int = MAX_LOGGED_POINTS) -> None:
    """Write ``result`` (a ``TwinResult``) of a run in ``scene`` to an .rrd file, with :func:`blueprint` as its layout.

    Parameters
    ----------
    path : str or Path
        The .rrd file.
    scene : sim.cell.scene.Scene
        The run's scene (its robot, target and placement).
    result : TwinResult
        The run.
    trajectory_stride : int
        Every how many samples of the touching program's trajectory a step is logged (touches always are).
    max_points : int
        At most this many cloud points are drawn (a random subset); each face's inliers at most a fifth of it.
    """
    import rerun as rr

    if max_points < 100:
        raise ValueError(f"max_points must be at least 100, got {max_points}")
    cfg = result.config
    rec = rr.RecordingStream("cubecal", recording_id=f"cubecal-{cfg.camera}-seed{cfg.seed}")
    rec.save(str(path), default_blueprint=blueprint())
    rng = np.random.default_rng(cfg.seed)  # only for subsampling what is drawn
    explain = _Explainer(rec, rr)
    target = scene.target
    ids = [str(i) for i in target.vertex_ids]
    n_vertices = len(ids)

    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    for name, centre, half, _ in scene.static_boxes:
        rec.log(f"world/{name}", rr.Boxes3D(centers=[centre], half_sizes=[half], colors=[[140, 115, 90] if name == "table" else [120, 130, 145]], fill_mode="solid"), static=True)
    rec.log("world/target", _transform(rr, scene.world_from_target), static=True)
    rec.log("world/target/mesh", rr.Mesh3D(vertex_positions=scene.mesh_vertices, triangle_indices=scene.mesh_triangles, albedo_factor=[215, 215, 230, 255]), static=True)
    rec.log("world/target/vertices_true", rr.Points3D(target.vertices_target, labels=ids, radii=0.0015, colors=[[255, 255, 255]]), static=True)

    # Robot links: shapes once (static, in link frames), poses on the step timeline.
    shapes: dict[str, list] = {}
    for link, link_from_shape, kind, dims in urdf_collision_shapes(str(scene.robot.urdf_path)):
        m = primitive_mesh(kind, dims)
        v = np.asarray(m.vertices) @ link_from_shape[:3, :3].T + link_from_shape[:3, 3]
        shapes.setdefault(link, []).append((v, np.asarray(m.triangles)))
    for link, parts in shapes.items():
        for k, (v, t) in enumerate(parts):
            rec.log(f"world/robot/{link}/shape{k}", rr.Mesh3D(vertex_positions=v, triangle_indices=t, albedo_factor=[245, 195, 15, 255]), static=True)
    robot = scene.robot
    links = sorted(shapes)

    def pose_arm(q) -> None:
        poses = robot.fk_all(q, reference="base_link")
        for link in links:
            rec.log(f"world/robot/{link}", _transform(rr, poses[link]))

    # 1. Touch.
    touch_sigma_mm = cfg.robot_errors.touch_sigma_m * 1e3 if cfg.noise else 0.0
    intro = (f"The robot's calibrated tool tip touches the piece's {n_vertices} vertices in a fixed order (the numbers on the piece). "
             "The controller reports each tip position in the robot's **base frame**: these are the points the camera will be tied to. "
             f"Each touch is off by a little (here sigma {touch_sigma_mm:.2f} mm, plus the arm's repeatability). "
             "White: the true vertices, which only the twin knows; red: the touched points the calibrator gets.")
    traj = result.touch.trajectory
    touched_world = apply_transform(scene.world_from_base, result.touch.touched_base)
    n_touched = 0
    step = 0
    for i, (q, label) in enumerate(traj):
        is_touch = label.endswith("touch")
        if not (is_touch or i % trajectory_stride == 0 or i == len(traj) - 1):
            continue
        rec.set_time("step", sequence=step)
        pose_arm(q)
        if step == 0:
            explain("touch", intro)
        if is_touch:
            n_touched += 1
            rec.log("world/touched", rr.Points3D(touched_world[:n_touched], labels=ids[:n_touched], radii=0.002, colors=[[255, 60, 60]]))
            p = result.touch.touched_base[n_touched - 1]
            explain("touch", intro + f"\n\n**Touch {n_touched} of {n_vertices}**: vertex {ids[n_touched - 1]} at {_mm(p)} in the base frame.")
        step += 1

    # 2. Capture (the reference capture of a several-capture fit).
    reference = 0 if result.mounted is None else int(result.mounted.reference)
    cap = result.capture if reference == 0 or result.simulated is None else result.simulated.captures[reference]
    q_cap = result.capture_joints_rad if reference == 0 or result.simulated is None else result.simulated.captures_joints_rad[reference]
    rec.set_time("step", sequence=step)
    pose_arm(q_cap)
    intr = cap.profile.intrinsics
    rec.log("world/camera_true", _transform(rr, cap.world_from_camera), rr.TransformAxes3D(0.08))
    k = np.array([[intr.fx_px, 0, intr.cx_px], [0, intr.fy_px, intr.cy_px], [0, 0, 1]])
    rec.log("world/camera_true/image", rr.Pinhole(image_from_camera=k, resolution=[intr.width_px, intr.height_px], camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=0.15))
    rec.log("world/camera_true/image/depth", rr.DepthImage(cap.depth_m.astype(np.float32), meter=1.0))
    cloud = cap.cloud_camera
    sub = rng.choice(len(cloud), size=max_points, replace=False) if len(cloud) > max_points else np.arange(len(cloud))
    rec.log("world/camera_true/cloud", rr.Points3D(cloud[sub], radii=0.0006, colors=[[170, 170, 170]]))
    fusion = cfg.fusion if cfg.fusion is not None else cap.profile.fusion
    how = (f"a KinectFusion scan: {cfg.scan.frames} depth frames taken as the arm sweeps a little, fused into one surface" if fusion and cfg.noise
           else "a single shot")
    several = "" if result.mounted is None else (f" This run takes {len(result.mounted.captures)} captures from different J1-J3 poses; "
                                                 f"this is capture {reference + 1}, the reference.")
    explain("capture", f"The arm moves to the capture pose, and the {cap.profile.name} camera on its forearm captures the piece ({how}). "
                       f"The cloud has {len(cloud)} points, in the camera's own optical frame (x right, y down, z forward)."
                       + ("" if len(sub) == len(cloud) else f" {len(sub)} of them are drawn.")
                       + " The depth image (right) is what the sensor measured, pixel by pixel. "
                       "The calibrator does not know where the camera is: that is what it solves for. "
                       "(The cloud is drawn where the camera really is, which only the twin knows.)" + several)
    step += 1

    # 3. Faces, one per step.
    cal = result.calibration
    measured = [f for f in cal.faces if f.n_inliers]
    faces_intro = ("RANSAC finds the piece's flat faces in the cloud: it draws three points at random, counts the points near the plane "
                   "through them, keeps the plane most points agree with, and repeats on the points left. "
                   "Each plane is then named as one of the piece's faces by its direction and place.")
    for face in measured:
        rec.set_time("step", sequence=step)
        pts = cloud[face.inliers]
        if len(pts) > max(max_points // 5, 100):
            pts = pts[rng.choice(len(pts), max(max_points // 5, 100), replace=False)]
        color = _PALETTE[target.face_index(face.name) % len(_PALETTE)]
        rec.log(f"world/camera_true/planes/{face.name}", rr.Points3D(pts, radii=0.0008, colors=[color]))
        rec.log(f"residuals/faces/{face.name}", rr.Scalars(face.rms_m * 1e3))
        explain("faces", faces_intro + f"\n\n**Face {face.name}**: {face.n_inliers} points, {face.rms_m * 1e3:.3f} mm RMS off its plane "
                                       "(the camera's noise on that face).")
        step += 1
    derived = [f for f in cal.faces if not f.n_inliers]
    if derived:
        rec.set_time("step", sequence=step)
        lines = "; ".join(f"{f.name} from {', '.join(f.derived_from)}" for f in derived)
        explain("faces", faces_intro + f"\n\nThe faces the camera cannot see are **derived** from a parallel face it sees, shifted by the piece's "
                                       f"known size: {lines}.")
        step += 1

    # 4. The vertices, one per step.
    used_ids = [str(i) for i in cal.vertex_ids]
    if cfg.estimator == "intersect":
        vertex_intro = ("Each vertex is where its three faces meet: the three plane equations, solved together, give one point in the "
                        "camera frame. This is the paper's method.")
    else:
        vertex_intro = ("The paper intersects each vertex's three planes. cubecal's default estimator (`--estimator model`) fits the whole "
                        "piece to every face's points at once, as one rigid pose, and takes the vertices from the fitted piece: the same "
                        "vertices, with every face's points helping each of them.")
    face_names = target.face_names
    for n, vid in enumerate(cal.vertex_ids, start=1):
        rec.set_time("step", sequence=step)
        rec.log("world/camera_true/vertices_detected", rr.Points3D(cal.vertices_camera[:n], labels=used_ids[:n], radii=0.002, colors=[[40, 200, 255]]))
        faces = ", ".join(face_names[j] for j in target.vertex_faces[int(np.flatnonzero(target.vertex_ids == vid)[0])])
        explain("vertices", vertex_intro + f"\n\n**Vertex {vid}** (faces {faces}) at {_mm(cal.vertices_camera[n - 1])} in the camera frame.")
        step += 1

    # 5. Kabsch.
    rec.set_time("step", sequence=step)
    errors = run_vertex_errors(scene, result)  # the residuals and the true errors, as summary.png draws them
    base_from_camera_est = estimated_base_from_camera(result)
    world_from_camera_est = scene.world_from_base @ base_from_camera_est
    rec.log("world/camera_estimated", _transform(rr, world_from_camera_est), rr.TransformAxes3D(0.12))
    estimated_world = apply_transform(world_from_camera_est, cal.vertices_camera)
    rec.log("world/vertices_estimated", rr.Points3D(estimated_world, labels=used_ids, radii=0.0018, colors=[[40, 200, 255]]))
    touched_used = apply_transform(scene.world_from_base, cal.touched_base)
    err = -errors["residual_mm"] * 1e-3 @ scene.world_from_base[:3, :3].T  # touched -> estimated, world frame
    norms_mm = np.linalg.norm(errors["residual_mm"], axis=1)
    labels = [f"{i}: {e:.3f} mm" for i, e in zip(used_ids, norms_mm)]
    rec.log("world/vertex_errors_x100", rr.Arrows3D(origins=touched_used, vectors=err * 100.0, labels=labels, colors=[[255, 120, 0]]))
    rec.log("residuals/per_vertex/kabsch_mm", rr.BarChart(norms_mm, abscissa=np.asarray(cal.vertex_ids, float), color=[255, 120, 0]))
    stacked = ("" if result.mounted is None else
               f" With {result.mounted.n_used} captures used, one `mount_from_camera` (camera to forearm) is fitted to all of them at once, "
               "and `base_from_camera` is it at this pose.")
    explain("kabsch", f"Each vertex is now known twice: touched (base frame) and seen (camera frame). Kabsch's method finds the one rotation and "
                      "translation that carries the seen points onto the touched ones with the least squared distance: the singular value "
                      "decomposition of their cross-covariance gives the rotation, the centroids the translation. That is `base_from_camera`, "
                      "written as a 4x4 matrix." + stacked
                      + f"\n\nWhat is left (orange arrows, magnified 100 times; bars, right) is the **residual**: {np.sqrt(np.mean(norms_mm**2)):.3f} mm RMS over "
                      f"{len(norms_mm)} vertices. A real cell sees only this, and the predicted error bar the report gives.")
    step += 1

    # 6. The truth.
    rec.set_time("step", sequence=step)
    true_error_mm = errors["true_error_mm"]
    rec.log("residuals/per_vertex/true_error_mm", rr.BarChart(true_error_mm, abscissa=np.asarray(target.vertex_ids, float), color=[40, 200, 255]))
    e = result.errors
    other = ""
    sim_cell = result.simulated
    if sim_cell is not None and result.mount_from_camera_estimate is not None:
        from calib import UrdfArm, camera_pose

        arm = UrdfArm.from_urdf(scene.robot.urdf_path)
        others = [("captures", k, q, true) for k, (q, true) in enumerate(zip(sim_cell.captures_joints_rad, sim_cell.captures_base_from_camera_true)) if k != reference]
        others += [("unseen_poses", k, q, true) for k, (q, true) in enumerate(zip(sim_cell.unseen_joints_rad, sim_cell.unseen_base_from_camera_true))]
        for kind, k, q, true in others:
            est = camera_pose(arm, result.mount_from_camera_estimate, q, mount_link=result.mount_link)
            name = f"world/{kind}/{k + 1}"
            rec.log(f"{name}/true", _transform(rr, scene.world_from_base @ true), rr.TransformAxes3D(0.06))
            rec.log(f"{name}/estimated", _transform(rr, scene.world_from_base @ est), rr.TransformAxes3D(0.08))
        if "unseen_pose_mapping_error_rms_mm" in e and len(sim_cell.unseen_joints_rad):
            other = (f" The camera rides the forearm, so the estimate must also hold where the arm has not been: at {len(sim_cell.unseen_joints_rad)} "
                     f"poses the fit never saw (small axes in the cell), the mapping error is {e['unseen_pose_mapping_error_rms_mm']:.3f} mm RMS.")
    explain("truth", "The twin knows where the camera really is (the smaller axes at the camera) and compares the estimate with it: "
                     f"its rotation is **{e['rotation_error_deg']:.4f} deg** off and its origin **{e['translation_error_mm']:.3f} mm**. "
                     f"Mapping a point of the work volume through the estimate puts it **{e['work_volume_mapping_error_rms_mm']:.3f} mm** (RMS) from "
                     "where it really is." + other
                     + "\n\nThe blue bars (right) are each vertex's true error through the estimate, beside its residual (orange): "
                     "the residual is what the cell can see, the true error what it cannot. Try `--touch-sigma-mm 0.5`, `--camera kinect360` "
                     "or `--no-noise` to see what moves them.")
    rec.flush()
    rec.disconnect()  # closes the file sink
