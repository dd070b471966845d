"""Rerun recording of a twin run: the touching program, the capture, the planes, the vertices and the errors.

Entities (world frame = robot base_link, z up; the camera entity uses the
optical frame, x right, y down, z forward):

- ``world/table``, ``world/target`` (mesh), ``world/target/vertices_true``
- ``world/robot/<link>``: link frames on the ``step`` timeline, with their collision shapes
- ``world/touched``: the touched points (as reported), growing along ``step``
- ``world/camera_true`` (frame, pinhole, ``depth``), ``world/camera_true/cloud``
- ``world/camera_true/planes/<face>``: each detected face's inliers in its colour
- ``world/camera_true/vertices_detected``
- ``world/camera_estimated``: the calibrated camera frame
- ``world/vertex_errors_x100``: touched point -> estimated point, magnified 100 times
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from calib import apply_transform

from ..cell.geometry import primitive_mesh, urdf_collision_shapes

__all__ = ["record_twin", "MAX_LOGGED_POINTS"]

#: Clouds are subsampled to this many points in the recording (the PLY keeps them all).
MAX_LOGGED_POINTS = 300_000

_PALETTE = np.array(
    [[230, 25, 75], [60, 180, 75], [255, 225, 25], [0, 130, 200], [245, 130, 48], [145, 30, 180], [70, 240, 240], [240, 50, 230], [210, 245, 60], [250, 190, 212], [0, 128, 128], [220, 190, 255]],
    np.uint8,
)


def _transform(rr, m: np.ndarray):
    return rr.Transform3D(translation=m[:3, 3], mat3x3=m[:3, :3])


def record_twin(path: str | Path, *, scene, result, trajectory_stride: int = 4) -> None:
    """Write ``result`` (a ``TwinResult``) of a run in ``scene`` to an .rrd file."""
    import rerun as rr

    cfg = result.config
    rec = rr.RecordingStream("cubecal", recording_id=f"cubecal-{cfg.camera}-seed{cfg.seed}")
    rec.save(str(path))
    rng = np.random.default_rng(cfg.seed)  # only for subsampling what is drawn

    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    for name, centre, half, _ in scene.static_boxes:
        rec.log(f"world/{name}", rr.Boxes3D(centers=[centre], half_sizes=[half], colors=[[140, 115, 90] if name == "table" else [120, 130, 145]], fill_mode="solid"), static=True)
    wt = scene.world_from_target
    rec.log("world/target", _transform(rr, wt), static=True)
    rec.log("world/target/mesh", rr.Mesh3D(vertex_positions=scene.mesh_vertices, triangle_indices=scene.mesh_triangles, albedo_factor=[215, 215, 230, 255]), static=True)
    ids = [str(i) for i in scene.target.vertex_ids]
    rec.log("world/target/vertices_true", rr.Points3D(scene.target.vertices_target, labels=ids, radii=0.0015, colors=[[255, 255, 255]]), static=True)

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
    traj = result.touch.trajectory
    touched_world = apply_transform(scene.world_from_base, result.touch.touched_base)
    n_touched = 0
    step = 0
    for i, (q, label) in enumerate(traj):
        is_touch = label.endswith("touch")
        if not (is_touch or i % trajectory_stride == 0 or i == len(traj) - 1):
            continue
        rec.set_time("step", sequence=step)
        poses = robot.fk_all(q, reference="base_link")
        for link in links:
            rec.log(f"world/robot/{link}", _transform(rr, poses[link]))
        if is_touch:
            n_touched += 1
            rec.log("world/touched", rr.Points3D(touched_world[:n_touched], labels=ids[:n_touched], radii=0.002, colors=[[255, 60, 60]]))
        step += 1

    # The capture.
    rec.set_time("step", sequence=step)
    poses = robot.fk_all(result.capture_joints_rad, reference="base_link")
    for link in links:
        rec.log(f"world/robot/{link}", _transform(rr, poses[link]))
    cap = result.capture
    intr = cap.profile.intrinsics
    rec.log("world/camera_true", _transform(rr, cap.world_from_camera), rr.TransformAxes3D(0.08))
    k = np.array([[intr.fx_px, 0, intr.cx_px], [0, intr.fy_px, intr.cy_px], [0, 0, 1]])
    rec.log("world/camera_true/image", rr.Pinhole(image_from_camera=k, resolution=[intr.width_px, intr.height_px], camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=0.15))
    rec.log("world/camera_true/image/depth", rr.DepthImage(cap.depth_m.astype(np.float32), meter=1.0))
    cloud = cap.cloud_camera
    sub = rng.choice(len(cloud), size=min(MAX_LOGGED_POINTS, len(cloud)), replace=False) if len(cloud) > MAX_LOGGED_POINTS else np.arange(len(cloud))
    rec.log("world/camera_true/cloud", rr.Points3D(cloud[sub], radii=0.0006, colors=[[170, 170, 170]]))

    cal = result.calibration
    for fi, face in enumerate(cal.faces):
        if not face.n_inliers:
            continue
        pts = cloud[face.inliers]
        if len(pts) > 40_000:
            pts = pts[rng.choice(len(pts), 40_000, replace=False)]
        color = _PALETTE[scene.target.face_index(face.name) % len(_PALETTE)]
        rec.log(f"world/camera_true/planes/{face.name}", rr.Points3D(pts, radii=0.0008, colors=[color]))
    used_ids = [str(i) for i in cal.vertex_ids]
    rec.log("world/camera_true/vertices_detected", rr.Points3D(cal.vertices_camera, labels=used_ids, radii=0.002, colors=[[40, 200, 255]]))

    world_from_camera_est = scene.world_from_base @ (cal.base_from_camera if result.base_from_camera_estimate is None else result.base_from_camera_estimate)
    rec.log("world/camera_estimated", _transform(rr, world_from_camera_est), rr.TransformAxes3D(0.12))
    estimated_world = apply_transform(world_from_camera_est, cal.vertices_camera)
    err = estimated_world - apply_transform(scene.world_from_base, cal.touched_base)
    labels = [f"{i}: {np.linalg.norm(e) * 1e3:.3f} mm" for i, e in zip(used_ids, err)]
    rec.log("world/vertex_errors_x100", rr.Arrows3D(origins=apply_transform(scene.world_from_base, cal.touched_base), vectors=err * 100.0, labels=labels, colors=[[255, 120, 0]]))
    # The other poses: the camera where it really was (captures) or would be (unseen poses), and where the calibration puts it.
    sim_cell = result.simulated
    if sim_cell is not None and result.mount_from_camera_estimate is not None:
        from calib import UrdfArm, camera_pose

        arm = UrdfArm.from_urdf(scene.robot.urdf_path)
        for kind, joints, truths in (("captures", sim_cell.captures_joints_rad[1:], sim_cell.captures_base_from_camera_true[1:]),
                                     ("unseen_poses", sim_cell.unseen_joints_rad, sim_cell.unseen_base_from_camera_true)):
            for k, (q, true) in enumerate(zip(joints, truths)):
                est = camera_pose(arm, result.mount_from_camera_estimate, q, mount_link=result.mount_link)
                name = f"world/{kind}/{k + 2 if kind == 'captures' else k + 1}"
                rec.log(f"{name}/true", _transform(rr, scene.world_from_base @ true), rr.TransformAxes3D(0.06))
                rec.log(f"{name}/estimated", _transform(rr, scene.world_from_base @ est), rr.TransformAxes3D(0.08))
    rec.flush()
    rr_disconnect = getattr(rec, "disconnect", None)
    if rr_disconnect is not None:
        rr_disconnect()
