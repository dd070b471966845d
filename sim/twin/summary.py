"""The demo's picture: the piece, the per-vertex errors (the paper's figure 8 for this run) and the camera frames.

``cubecal demo`` writes it as ``summary.png`` beside ``recording.rrd``, for anyone without Rerun.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from calib import apply_transform, atomic_write, invert_transform, matrix_from_rotvec, rotvec_from_matrix

from ..cell.figures import draw_target

__all__ = ["plot_run_summary", "run_vertex_errors", "estimated_base_from_camera", "FRAME_MAGNIFICATION"]

#: The camera-frame panel magnifies the estimate's difference from the truth (its shift and its turn) this many times.
FRAME_MAGNIFICATION = 100.0


def run_vertex_errors(scene, result) -> dict:
    """Per vertex, the fit's residual and the estimate's true error (mm, robot ``base`` frame).

    Returns
    -------
    dict
        ``vertex_ids`` (the fit's vertices), ``residual_mm`` ((n, 3): touched - the seen vertex through the estimate, the
        paper's figure 8), ``true_ids`` (every vertex of the target), ``true_error_mm`` ((V,): how far the estimate maps
        each true vertex, seen from the true camera, from where it is).
    """
    cal = result.calibration
    base_from_camera = estimated_base_from_camera(result)
    residual = cal.touched_base - apply_transform(base_from_camera, cal.vertices_camera)
    vertices_base = apply_transform(invert_transform(scene.world_from_base) @ scene.world_from_target, scene.target.vertices_target)
    through = apply_transform(base_from_camera @ invert_transform(result.base_from_camera_true), vertices_base)
    return {"vertex_ids": np.asarray(cal.vertex_ids), "residual_mm": residual * 1e3, "true_ids": np.asarray(scene.target.vertex_ids),
            "true_error_mm": np.linalg.norm(through - vertices_base, axis=1) * 1e3}


def _nice_ceiling(x: float) -> float:
    """The least of 1, 2, 5 x 10^k at or above ``x`` (> 0)."""
    k = np.floor(np.log10(x))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * 10**k >= x * (1 - 1e-12):
            return float(m * 10**k)
    return float(10 ** (k + 1))


def _frame_panel(ax, base_from_camera_true: np.ndarray, base_from_camera_est: np.ndarray, errors: dict) -> None:
    """The true camera frame and the estimated one, their difference magnified (camera optical frame axes: x red, y green, z blue).

    The turn is magnified ``FRAME_MAGNIFICATION`` times (10 times when that would pass 45 degrees); the shift is drawn to a
    scale of one axis length per a round number of mm, at least 1.5 times the shift.
    """
    true_rot = base_from_camera_true[:3, :3]
    delta = invert_transform(base_from_camera_true) @ base_from_camera_est  # the estimate in the true camera's frame
    turn = rotvec_from_matrix(delta[:3, :3])
    magnify = FRAME_MAGNIFICATION if np.degrees(np.linalg.norm(turn)) * FRAME_MAGNIFICATION <= 45.0 else 10.0
    shift_mm = float(np.linalg.norm(delta[:3, 3]) * 1e3)
    axis_mm = _nice_ceiling(max(1.5 * shift_mm, 1e-3))
    shown = np.eye(4)
    shown[:3, :3] = matrix_from_rotvec(turn * magnify)
    shown[:3, 3] = delta[:3, 3] * 1e3 / axis_mm
    colors = ("tab:red", "tab:green", "tab:blue")
    for frame, style, name in ((np.eye(4), "-", "true"), (shown, "--", "estimated")):
        # Drawn in the base frame's orientation, at the true camera's origin.
        r = true_rot @ frame[:3, :3]
        o = true_rot @ frame[:3, 3]
        for axis in range(3):
            ax.plot(*np.column_stack([o, o + r[:, axis]]), style, color=colors[axis], lw=2.2 if style == "-" else 1.6,
                    label=f"{name}: x, y, z axes" if axis == 0 else None)
        ax.scatter(*o, color="k", s=12 if style == "-" else 24, marker="o" if style == "-" else "x")
    for setter in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
        setter(-1.3, 1.3)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_zticks([])
    ax.set_xlabel("base x")
    ax.set_ylabel("base y")
    ax.set_zlabel("base z")
    ax.set_title(f"the camera frame: true (solid) and estimated (dashed)\nturned {errors['rotation_error_deg']:.4f} deg (drawn {magnify:.0f} times larger), "
                 f"moved {errors['translation_error_mm']:.3f} mm\n(drawn to scale: one axis length = {axis_mm:g} mm)", fontsize=9)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, 1.0))


def plot_run_summary(path: str | Path, *, scene, result) -> None:
    """Write the run's summary PNG to ``path`` (atomically): the piece, the per-vertex errors and the camera frames."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cfg = result.config
    e = result.errors
    errs = run_vertex_errors(scene, result)
    fig = plt.figure(figsize=(17, 5.8), dpi=110)
    ax_piece = fig.add_subplot(1, 3, 1, projection="3d", computed_zorder=False)
    ax_bars = fig.add_subplot(1, 3, 2)
    ax_frame = fig.add_subplot(1, 3, 3, projection="3d")

    res = errs["residual_mm"]
    norms = np.linalg.norm(res, axis=1)
    x = np.arange(len(errs["vertex_ids"]))
    ax_bars.bar(x - 0.2, norms, width=0.4, color="#e07b20", label=f"residual (what the cell sees): RMS {np.sqrt(np.mean(norms**2)):.3f} mm")
    true_by_id = dict(zip(errs["true_ids"].tolist(), errs["true_error_mm"].tolist()))
    true_used = np.array([true_by_id[int(v)] for v in errs["vertex_ids"]])
    ax_bars.bar(x + 0.2, true_used, width=0.4, color="#2b8cc4", label=f"true error (only the twin knows): RMS {np.sqrt(np.mean(true_used**2)):.3f} mm")
    for c, marker in zip(range(3), ("x", "+", "1")):
        ax_bars.plot(x - 0.2, np.abs(res[:, c]), marker, color="k", ms=4, alpha=0.7, ls="none", label=f"|{'xyz'[c]}| of the residual")
    ax_bars.set_xticks(x, [str(v) for v in errs["vertex_ids"]])
    ax_bars.set_xlabel("vertex (in touch order)")
    ax_bars.set_ylabel("distance, robot base frame (mm)")
    ax_bars.set_title("per vertex: touched minus seen-and-mapped (the paper's figure 8),\nand the true error", fontsize=9)
    top = float(max(norms.max(initial=0.0), true_used.max(initial=0.0)))
    ax_bars.set_ylim(0.0, 1.45 * top if top > 0 else 1.0)  # headroom: the legend sits above the tallest bar
    ax_bars.legend(fontsize=7, loc="upper left", ncol=2)
    ax_bars.grid(True, axis="y", alpha=0.3)

    _frame_panel(ax_frame, result.base_from_camera_true, estimated_base_from_camera(result), e)
    captures = "" if result.mounted is None else f", {result.mounted.n_used} of {len(result.mounted.captures)} captures"
    fig.suptitle(f"cubecal demo ({cfg.camera}, seed {cfg.seed}, the {cfg.estimator} estimator{captures}{'' if cfg.noise else ', noise-free'}): "
                 f"work-volume mapping error {e['work_volume_mapping_error_rms_mm']:.3f} mm RMS", fontsize=11)
    draw_target(fig, ax_piece, scene.target, title=f"{scene.target.name}: the vertices in touch order\n(hollow: a face derived from a parallel one)",
                fontsize=9)
    fig.subplots_adjust(top=0.84)  # room for the title above the panels' own (the labels move with their axes)
    atomic_write(Path(path), lambda tmp: fig.savefig(tmp, format="png"))
    plt.close(fig)


def estimated_base_from_camera(result) -> np.ndarray:
    """The run's estimated ``base_from_camera`` (4, 4), metres: the stacked fit's with several captures."""
    return result.calibration.base_from_camera if result.base_from_camera_estimate is None else result.base_from_camera_estimate
