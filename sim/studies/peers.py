"""Side by side with the standard method: OpenCV's hand-eye solvers and cubecal's, on the same arm and the same errors.

Each trial is one cell of one camera (the LR Mate's default cell, seed ``trial_seed(seed, t)``): one arm with its
drawn kinematic errors, one camera, and every method below run on it. The truth is the twin's; no method sees it.

Methods (``method`` in ``peers.csv``; the operator's cost in ``touches``, ``poses`` and ``captures``):

- ``cubecal``: the paper's method as cubecal runs it: the tool touches the piece's 15 vertices, one capture
  (``poses`` 1), or ``CUBECAL_CAPTURES`` captures from J1-J3 poses fitted as one ``mount_from_camera`` (the
  forearm-aware fit, ``poses`` K). ``cubecal demo --captures K``'s run.
- ``cubecal-gls``: the same K captures, fitted with each capture's own camera error estimated under the datasheet's
  per-capture prior (``calib.fit_with_capture_errors``; ``cubecal demo --captures K --stacked-fit gls``).
- ``board-<solver>``: a ChArUco board (``sim.cell.board.BoardSpec()``) lies on the table beside the piece
  (``sim.twin.board_view.board_placement_in_view``). The arm takes N poses that see it (``sim.twin.poses.board_pose_set``:
  the capture poses' J1-J3 grid and farthest-point rule, with the board in the 2D camera's view); at each the
  profile's 2D camera takes an image (``sim.twin.images.capture_image``: ray-cast, blurred, noisy, 8-bit); OpenCV
  detects the board and solves PnP (``sim.peers.charuco.detect_board``); the arm reports its joints and the nominal
  kinematics give ``base_from_mount``; each of the 5 ``calibrateHandEye`` and 2 ``calibrateRobotWorldHandEye`` solvers
  gives ``mount_from_camera`` (``sim.peers.handeye``). The Kinect's RGB camera sits 25 mm beside its IR camera; the
  documented offset (``sim.sensors.color``) carries the result to the depth camera, exactly as the twin builds it.
- ``cubes-<solver>``: the touch-free three-cube variant (``sim.peers.cubes``): N captures of the piece from N poses
  (the forearm fit's pose set), the piece's pose in each from the calibrator's model fit, the same 7 solvers.

Error sources, where they apply: the arm's absolute accuracy (its kinematics drawn off the nominal, ``RobotErrorModel``
with ``absolute_accuracy=True``) for every method, since every method reads the arm's reported joints through the
nominal model; the touch error and repeatability for cubecal's touches (repeatability acts on taught points only: at a
pose the controller reports the joints it reached); the camera's random and per-capture errors for every capture
(``sim.sensors.structured_light``), and the 2D camera's blur, shot and read noise for every image. ``--no-noise`` turns
every source off.

Errors (``peers.csv``), each against the truth: at the capture pose, the estimate's ``base_from_camera`` (through the
nominal kinematics) against the camera's true pose, its rotation (degrees) and origin (mm) and the mapping error RMS
over the work volume (mm); and the mapping error RMS over the work volume at ``UNSEEN_POSES`` poses no method saw
(mm). ``used`` is how many of the ``poses`` taken gave the board's or the piece's pose (an image with too few
corners, a cloud the calibrator refuses, is dropped as a user would drop it). ``closure_rms_mm`` is what a real cell
can see of a solver's error without any truth: the RMS spread of the board's (or piece's) position in the base frame
over the poses, ``base_from_mount[i] @ mount_from_camera @ camera_from_board[i]``. A solver that fails without
raising (OpenCV's TSAI logs "Not enough informative motions" and still returns an answer) shows there. ``time_s`` is
the method's own computing time (detection, PnP and solver; or locating and fitting), not the twin's rendering or
capturing.
"""

from __future__ import annotations

import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from calib import InputError

from ..twin.scan_frames import SCAN_FRAMES

__all__ = ["PEER_CAMERAS", "POSE_COUNTS", "CUBECAL_CAPTURES", "UNSEEN_POSES", "QUICK", "CSV_COLUMNS", "peer_robot_errors", "peers_trial",
           "run_peers", "print_peers"]

PEER_CAMERAS = ("zivid-one-plus-m", "kinect360")
#: The pose counts of the board and touch-free methods by default.
POSE_COUNTS = (5, 10, 20)
#: cubecal's several-capture fit uses this many captures (``cubecal demo --captures 4``).
CUBECAL_CAPTURES = 4
#: Poses no method saw, for the unseen-pose error (the twin's default).
UNSEEN_POSES = 5
#: ``--quick``: fewer pose counts, one trial per camera (the default Kinect scan).
QUICK = {"poses": (5, 10), "trials": 1, "frames": SCAN_FRAMES}
CSV_COLUMNS = ("method", "family", "solver", "camera", "poses", "used", "trial", "seed", "touches", "captures", "images", "status",
               "rotation_error_deg", "translation_error_mm", "work_volume_error_rms_mm", "unseen_pose_error_rms_mm", "closure_rms_mm", "time_s")


def peer_robot_errors():
    """The arm's error model of the study: the twin's default touch error and repeatability, and absolute accuracy on."""
    from ..cell.robot_errors import RobotErrorModel

    return RobotErrorModel(absolute_accuracy=True)


def _errors(nominal, mount_link: str, mount_from_camera: np.ndarray, q0: np.ndarray, base_from_camera_true: np.ndarray, work: np.ndarray,
            unseen_q: np.ndarray, unseen_true: np.ndarray) -> dict:
    from ..twin.metrics import mapping_errors, pose_errors, unseen_pose_errors

    estimate = nominal.fk(q0[None], mount_link)[0] @ mount_from_camera
    pose = pose_errors(estimate, base_from_camera_true)
    return {"rotation_error_deg": pose["rotation_deg"], "translation_error_mm": pose["translation_mm"],
            "work_volume_error_rms_mm": mapping_errors(estimate, base_from_camera_true, work)["rms_mm"],
            "unseen_pose_error_rms_mm": unseen_pose_errors(nominal, mount_from_camera, mount_link, unseen_q, unseen_true, work)["rms_mm"]}


def _solver_rows(base: dict, family: str, base_from_mount: np.ndarray, camera_from_x: np.ndarray, attempted: np.ndarray, counts: tuple[int, ...],
                 seconds_per_pose: np.ndarray, errors_of, depth_from_color: np.ndarray | None = None) -> list[dict]:
    """One row per solver and pose count N: the poses among the first N taken that gave a pose of the board or piece.

    ``attempted[i]`` is the index, in the order taken, of the pose of row i of ``base_from_mount`` and ``camera_from_x``
    (a pose whose image or capture gave nothing is missing from them, as a user would drop it).
    """
    from ..peers.handeye import METHODS, HandEyeFailure, solve_all

    rows = []
    for n in counts:
        use = np.flatnonzero(attempted < n)
        row = {**base, "family": family, "poses": n, "used": int(len(use))}
        try:
            t0 = time.perf_counter()
            results = solve_all(base_from_mount[use], camera_from_x[use])
        except InputError as exc:  # too few usable poses, or too little motion in them: the solvers' refusal, a result
            rows += [{**row, "method": f"{family}-{m}", "solver": m, "status": f"refused: {exc}"} for m in METHODS]
            continue
        solve_s = (time.perf_counter() - t0) / len(results)
        for m, res in results.items():
            r = {**row, "method": f"{family}-{m}", "solver": m, "time_s": float(seconds_per_pose[use].sum() + solve_s)}
            if isinstance(res, HandEyeFailure):
                rows.append({**r, "status": f"failed: {res.message.splitlines()[0]}"})
                continue
            mount = res.mount_from_camera if depth_from_color is None else res.mount_from_camera @ np.linalg.inv(depth_from_color)
            rows.append({**r, "status": "ok", "closure_rms_mm": res.board_spread_m * 1e3, **errors_of(mount)})
    return rows


def peers_trial(spec: dict) -> list[dict]:
    """Every method on one cell: ``spec`` = ``{"camera", "trial", "seed", "poses": [N...], "noise": bool, "frames": int}``."""
    import calib

    from ..cell.board import BoardSpec
    from ..cell.robot_errors import make_arm, robot_streams
    from ..cell.scene import Scene
    from ..peers.charuco import detect_board
    from ..peers.cubes import target_poses
    from ..sensors.color import get_color_camera
    from ..twin.board_view import board_placement_in_view
    from ..twin.capture import ScanOptions
    from ..twin.images import capture_image
    from ..twin.metrics import work_volume_base
    from ..twin.poses import board_pose_set, board_view_pose
    from ..twin.run import TwinConfig, run_twin, simulate_cell
    from ..twin.views import resolve_cell

    camera, seed, noise = spec["camera"], int(spec["seed"]), bool(spec["noise"])
    counts = tuple(int(n) for n in spec["poses"])
    base = {"camera": camera, "trial": spec["trial"], "seed": seed}
    model = peer_robot_errors() if noise else peer_robot_errors().off()
    config = TwinConfig(camera=camera, seed=seed, robot_errors=model, noise=noise, unseen_poses=UNSEEN_POSES, scan=ScanOptions(frames=int(spec["frames"])))
    rows = []
    cell = resolve_cell(config)
    board_spec = BoardSpec()
    with Scene(cell.robot, cell.target, cell.placement) as scene:
        work = work_volume_base(scene)
        placement = board_placement_in_view(scene, cell.capture_joints_rad, camera=camera, spec=board_spec)
    nominal = calib.UrdfArm.from_urdf(cell.robot.urdf_path)  # the calibrator's view of the arm
    mount_link = nominal.default_mount_link("camera_optical")

    # cubecal: the touches and one capture; then K captures fitted together, by Kabsch and by GLS (the same captures, kept in a
    # scratch cache for the trial, from which the cubes' N captures below take their first K scans). Their truth serves every method.
    with tempfile.TemporaryDirectory(prefix="cubecal-peers-") as cache:
        runs = [run_twin(replace(config, captures=k, stacked_fit=fit), capture_cache=cache)
                for k, fit in ((1, "kabsch"), (CUBECAL_CAPTURES, "kabsch"), (CUBECAL_CAPTURES, "gls"))]
        truth = runs[0].simulated
        q0, unseen_q, unseen_true = truth.captures_joints_rad[0], truth.unseen_joints_rad, truth.unseen_base_from_camera_true
        base_from_camera_true0 = truth.captures_base_from_camera_true[0]

        def errors_of(mount_from_camera: np.ndarray) -> dict:
            return _errors(nominal, mount_link, mount_from_camera, q0, base_from_camera_true0, work, unseen_q, unseen_true)

        for r in runs:
            k, gls = r.config.captures, r.config.stacked_fit == "gls"
            rows.append({**base, "method": "cubecal-gls" if gls else "cubecal", "family": "cubecal",
                         "solver": "forearm fit, gls" if gls else ("kabsch" if k == 1 else "forearm fit"), "poses": k,
                         "touches": len(r.calibration.vertex_ids), "captures": k, "images": 0, "used": k if r.mounted is None else r.mounted.n_used, "status": "ok",
                         **errors_of(r.mount_from_camera_estimate), "time_s": r.timings_s["calibrate_s"]})

        # The same physical arm as the twin's runs (its kinematic errors come first from the seed's robot streams).
        touch_ss, _ = np.random.SeedSequence(seed).spawn(2)
        physical = make_arm(cell.robot, model, robot_streams(touch_ss)).physical

        # The board: N images from N poses that see it.
        color = get_color_camera(camera)
        image_ss = np.random.SeedSequence(seed, spawn_key=(3,))
        with Scene(cell.robot, cell.target, cell.placement, board=(board_spec, placement)) as scene:
            q_board = board_pose_set(scene, board_view_pose(scene, q0, camera=camera), max(counts), camera=camera)
            base_from_mount, color_from_board, seconds, attempted = [], [], [], []
            for k, q in enumerate(q_board):
                world_from_camera = physical.fk(q, "camera_optical", reference=cell.robot.root_frame)
                image = capture_image(scene, camera, q, rng=np.random.default_rng(np.random.SeedSequence(image_ss.entropy, spawn_key=(3, k))), noise=noise,
                                      world_from_camera=world_from_camera)
                t0 = time.perf_counter()
                obs = detect_board(image.image, board_spec, color.intrinsics)
                dt = time.perf_counter() - t0
                if obs is None:  # too few corners in this image: the pose is dropped, as a user would drop it
                    continue
                attempted.append(k)
                base_from_mount.append(nominal.fk(q[None], mount_link)[0])
                color_from_board.append(obs.camera_from_board)
                seconds.append(dt)
        board_rows = _solver_rows({**base, "touches": 0, "captures": 0}, "board", np.array(base_from_mount).reshape(-1, 4, 4),
                                  np.array(color_from_board).reshape(-1, 4, 4), np.array(attempted, int), counts, np.array(seconds), errors_of,
                                  depth_from_color=color.depth_from_color)
        rows += [{**r, "images": r["poses"]} for r in board_rows]

        # The touch-free cubes: N captures of the piece from the forearm fit's pose set, its pose in each from the model fit.
        _, simulated = simulate_cell(replace(config, captures=max(counts)), capture_cache=cache)
        clouds = [c.cloud_camera for c in simulated.captures]
        t0 = time.perf_counter()
        found = target_poses(clouds, cell.target, seed=seed)
        per_capture = (time.perf_counter() - t0) / len(clouds)
        q_used = simulated.captures_joints_rad[found.used]
        cube_rows = _solver_rows({**base, "touches": 0, "images": 0}, "cubes", nominal.fk(q_used, mount_link).reshape(-1, 4, 4), found.camera_from_target,
                                 found.used, counts, np.full(len(found.used), per_capture), errors_of)
        rows += [{**r, "captures": r["poses"]} for r in cube_rows]
        return rows


def run_peers(out: Path, *, trials: int = 10, poses: tuple[int, ...] = POSE_COUNTS, cameras: tuple[str, ...] = PEER_CAMERAS, seed: int = 0,
              noise: bool = True, frames: int = SCAN_FRAMES, workers: int = 1, progress: bool = True) -> dict:
    """Run the study into ``out``: ``peers.csv``, ``peers.png`` and ``summary.json`` (module docstring).

    Parameters
    ----------
    out : Path
        Output folder.
    trials : int
        Cells per camera; trial t has the seed ``trial_seed(seed, t)`` for every method.
    poses : tuple of int
        The board and touch-free methods' pose counts (each the first N of one pose set), each at least 3.
    cameras : tuple of str
        Camera profiles.
    seed : int
        The study's seed.
    noise : bool
        Every error source on (False: ``--no-noise``).
    frames : int
        Frames of a KinectFusion scan.
    workers : int
        Process-pool workers (1: in this process).
    progress : bool
        Show a progress bar.

    Returns
    -------
    dict
        ``rows`` (one per method, pose count and trial) and ``table`` (per camera, method and pose count: trials, ok,
        the medians of the errors and of the time).
    """
    from tqdm import tqdm

    from calib import write_json

    from ..sweeps.sweep import executor_map, trial_seed
    from .common import write_csv

    if trials < 1 or not poses or min(poses) < 3 or not cameras:
        raise InputError(f"--trials must be at least 1 and --poses a list of counts of at least 3, got {trials} and {poses}")
    out.mkdir(parents=True, exist_ok=True)
    specs = [{"camera": c, "trial": t, "seed": trial_seed(seed, t), "poses": list(poses), "noise": noise, "frames": frames}
             for c in cameras for t in range(trials)]
    rows: list[dict] = []
    with tqdm(total=len(specs), unit="cell", disable=not progress, file=sys.stderr) as bar:
        for result in executor_map(specs, workers=workers, executor="process", scheduler=None, fn=peers_trial):
            rows.extend(result)
            bar.update(1)
    order = {}
    for r in rows:
        order.setdefault(r["method"], len(order))
    rows.sort(key=lambda r: (cameras.index(r["camera"]), order[r["method"]], r["poses"], r["trial"]))
    write_csv(out / "peers.csv", list(CSV_COLUMNS), [tuple(r.get(c) for c in CSV_COLUMNS) for r in rows])
    table = summarise(rows, cameras)
    write_json(out / "summary.json", {"table": table, "trials": trials, "poses": list(poses), "seed": seed, "noise": noise, "frames": frames,
                                      "cameras": list(cameras)})
    plot_peers(rows, cameras, out / "peers.png")
    return {"rows": rows, "table": table}


def summarise(rows: list[dict], cameras: tuple[str, ...]) -> list[dict]:
    """Per camera, method and pose count: trials, ok, the cost, and the medians of the errors and time."""
    table = []
    keys = []
    for r in rows:
        k = (r["camera"], r["method"], r["poses"])
        if k not in keys:
            keys.append(k)
    for camera, method, n in keys:
        sel = [r for r in rows if (r["camera"], r["method"], r["poses"]) == (camera, method, n)]
        ok = [r for r in sel if r.get("status") == "ok"]

        def median(name: str) -> float:
            return float(np.median([r[name] for r in ok])) if ok else float("nan")

        table.append({"camera": camera, "method": method, "poses": n, "trials": len(sel), "ok": len(ok),
                      "touches": sel[0].get("touches"), "captures": sel[0].get("captures"), "images": sel[0].get("images"),
                      "rotation_error_deg": median("rotation_error_deg"), "translation_error_mm": median("translation_error_mm"),
                      "work_volume_error_rms_mm": median("work_volume_error_rms_mm"), "unseen_pose_error_rms_mm": median("unseen_pose_error_rms_mm"),
                      "unseen_p90_mm": float(np.percentile([r["unseen_pose_error_rms_mm"] for r in ok], 90)) if ok else float("nan"),
                      "time_s": median("time_s"), "used": median("used"),
                      "closure_rms_mm": median("closure_rms_mm") if ok and all(r.get("closure_rms_mm") is not None for r in ok) else float("nan"),
                      "refused": sorted({r["status"] for r in sel if r.get("status") != "ok"})})
    return table


def replot_peers(out: Path) -> None:
    """Redraw ``peers.png`` in ``out`` from its ``peers.csv`` and ``summary.json`` (the cameras), writing nothing else.

    Raises
    ------
    calib.InputError
        ``out`` lacks ``peers.csv`` or ``summary.json``.
    """
    import json

    from .common import read_csv, replot_folder

    def draw() -> None:
        rows = read_csv(out / "peers.csv", numbers=("unseen_pose_error_rms_mm",))
        for r in rows:
            r["poses"] = int(r["poses"])
        plot_peers(rows, tuple(json.loads((out / "summary.json").read_text())["cameras"]), out / "peers.png")

    replot_folder(out, command="cubecal study peers", needs=("peers.csv", "summary.json"), draw=draw)


#: The rows of the peers figure: the board with OpenCV's solvers, and the touch-free cubes with the same solvers; cubecal in both.
_PEER_PANELS = (("board", "a ChArUco board through OpenCV's solvers"), ("cubes", "the touch-free cubes through OpenCV's solvers"))


def plot_peers(rows: list[dict], cameras: tuple[str, ...], path: Path) -> None:
    """Per camera (columns) and peer family (rows: the board, the touch-free cubes): the unseen-pose mapping error (median over
    the trials) against the pose count, one line per solver, with cubecal's in every panel."""
    from .common import plain_log_ticks, plt as _plt, save_figure

    plt = _plt()
    fig, axes = plt.subplots(len(_PEER_PANELS), len(cameras), figsize=(6.0 * len(cameras), 4.0 * len(_PEER_PANELS)), dpi=110, squeeze=False,
                             layout="constrained")
    solvers = list(dict.fromkeys(r["solver"] for r in rows if r["family"] != "cubecal"))
    for col, camera in enumerate(cameras):
        for row, (family, words) in enumerate(_PEER_PANELS):
            ax = axes[row, col]
            methods = list(dict.fromkeys(r["method"] for r in rows if r["camera"] == camera and r["family"] in (family, "cubecal")))
            for m in methods:
                ok = [r for r in rows if r["camera"] == camera and r["method"] == m and r.get("status") == "ok"]
                ns = sorted({r["poses"] for r in ok})
                if not ns:
                    continue
                med = [np.median([r["unseen_pose_error_rms_mm"] for r in ok if r["poses"] == n]) for n in ns]
                if ok[0]["family"] == "cubecal":
                    style = dict(color="tab:red", lw=0, marker="*", markersize=13) if m == "cubecal-gls" else dict(color="k", lw=2.5, marker="s")
                    label = f"{m} (captures)"
                else:
                    solver = ok[0]["solver"]
                    style = dict(color=f"C{solvers.index(solver) % 10}", marker="o" if family == "board" else "^", alpha=0.85)
                    label = f"solver {solver}"
                ax.plot(ns, med, label=label, **style)
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xticks(sorted({r["poses"] for r in rows if r["camera"] == camera}))
            ax.xaxis.set_major_formatter(plt.FuncFormatter(lambda v, _: f"{v:g}"))
            ax.xaxis.set_minor_formatter(plt.NullFormatter())
            plain_log_ticks(ax.yaxis)
            ax.set_xlabel("poses (cubecal: captures)")
            ax.set_ylabel("mapping error at unseen poses,\nRMS over the work volume (mm)")
            ax.set_title(f"{camera}: cubecal and {words}", fontsize=9)
            ax.grid(True, which="both", alpha=0.3)
    from matplotlib.lines import Line2D

    shown = {}
    for ax in axes.flat:
        shown.update(zip(*reversed(ax.get_legend_handles_labels())))
    for s_ in solvers:  # a solver's colour, whatever its marker (circles: the board; triangles: the touch-free cubes)
        shown[f"solver {s_}"] = Line2D([], [], color=f"C{solvers.index(s_) % 10}")
    fig.legend(list(shown.values()), list(shown), loc="outside right upper", fontsize=8, title="median of the trials\n(lines hidden under\nanother agree with it)",
               title_fontsize=8)
    save_figure(fig, path)


def print_peers(res: dict, out: Path | None) -> None:
    """The table: per camera, method and pose count, the operator's cost and the median errors."""
    print(f"{'camera':<17} {'method':<18} {'poses':>5} {'used':>5} {'ok':>5} {'touch':>5} {'capt':>4} {'img':>4} {'rot_deg':>8} {'orig_mm':>8} "
          f"{'work_mm':>8} {'unseen_mm':>9} {'unseen_p90':>10} {'closure':>8} {'time_s':>7}")
    for t in res["table"]:
        print(f"{t['camera']:<17} {t['method']:<18} {t['poses']:>5} {t['used']:>5.1f} {t['ok']:>2}/{t['trials']:<2} {t['touches']:>5} {t['captures']:>4} "
              f"{t['images']:>4} {t['rotation_error_deg']:>8.4f} {t['translation_error_mm']:>8.3f} {t['work_volume_error_rms_mm']:>8.3f} "
              f"{t['unseen_pose_error_rms_mm']:>9.3f} {t['unseen_p90_mm']:>10.3f} {t['closure_rms_mm']:>8.3f} {t['time_s']:>7.3f}")
        for reason in t["refused"][:2]:
            print(f"    not ok: {reason}")
    if out is not None:
        print(f"wrote {out / 'peers.csv'}, {out / 'summary.json'} and {out / 'peers.png'}")
