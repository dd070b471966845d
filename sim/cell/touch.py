"""The scripted touching tool: visits the target's vertices in order and records the TCP as the robot reports it.

For each vertex the tool comes in along the vertex's approach direction (from
the target data) with the tip pointing at the corner: it hovers above, descends
to a pre-touch point 50 mm out, then moves in 2.5 mm steps until the tip
touches, and leaves the same way. Every waypoint is an IK solution seeded by
the previous one, and every waypoint is checked with pybullet's closest-point
queries: only the tip link may come within the contact distance of the piece
or the table.

The program touches the true corners with the nominal arm; the errors of a
real touch (operator, repeatability, absolute accuracy, TCP) are applied to its
joints by ``sim.cell.robot_errors.touch_with_errors``.

The program is the same for the same world and start (no random draw enters it), so it is planned once per process
for each: ``touch_vertices`` keeps the last ``PROGRAM_CACHE_SIZE`` programs, keyed by the scene's fingerprint
(``Scene.fingerprint``: the robot, the target, its placement and the static bodies), the start and the options, and
hands out copies. Trials of a study that differ only in their seeds plan it once.

Processes that share a folder named by the environment variable ``CUBECAL_PROGRAM_CACHE`` (``PROGRAM_CACHE_ENV``) share
their programs too: a program planned in one is written there (a pickle, atomically, named by a hash of the same key and
``PROGRAM_CACHE_VERSION``) and read by the others. The test suite sets it for its workers and their process pools (one
folder per test run); nothing else does unless a user sets it. The folder must hold programs of this code only: bump
``PROGRAM_CACHE_VERSION`` when the planner's output changes.
"""

from __future__ import annotations

import hashlib
import os
import pickle
from collections import OrderedDict
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from calib import apply_transform, atomic_write, invert_transform

from .robot_errors import make_arm, touch_with_errors
from .scene import Scene

__all__ = ["TouchOptions", "TouchResult", "TouchError", "touch_vertices", "teach_program"]

#: Only the tip may come closer than this to the piece or the table.
CONTACT_CLEARANCE_M = 1.0e-3
TIP_LINKS = ("torch_tip", "tcp")
#: Programs kept per process (a program's arrays take a few hundred kB).
PROGRAM_CACHE_SIZE = 16
_PROGRAMS: OrderedDict = OrderedDict()
#: The environment variable naming a folder of programs shared by processes (module docstring).
PROGRAM_CACHE_ENV = "CUBECAL_PROGRAM_CACHE"
#: Part of a shared program's name: bump it when the planner's output changes.
PROGRAM_CACHE_VERSION = 1
_REPLAN: list[bool] = [False]


def forget_programs() -> None:
    """Empty this process's cache of touching programs, so that the next ``touch_vertices`` plans anew, whatever the
    shared folder holds (a benchmark of a trial on a new cell)."""
    _PROGRAMS.clear()
    _REPLAN[0] = True


def _shared_program_path(key: tuple) -> Path | None:
    """The file of the program of ``key`` in the folder ``PROGRAM_CACHE_ENV`` names, or None without one."""
    folder = os.environ.get(PROGRAM_CACHE_ENV)
    if not folder:
        return None
    digest = hashlib.sha256(repr((PROGRAM_CACHE_VERSION, key[0], key[1].hex(), key[2])).encode()).hexdigest()[:32]
    return Path(folder) / f"program-{digest}.pkl"


class TouchError(RuntimeError):
    """The scripted tool could not touch a vertex without collision."""


@dataclass(frozen=True)
class TouchOptions:
    pre_touch_m: float = 0.05
    step_m: float = 2.5e-3
    hover_above_m: float = 0.08


@dataclass(frozen=True, eq=False)
class TouchResult:
    """touched_base : (V,3) metres, TCP as reported, robot base frame (the program's own: exactly the corners).
    true_touch_base : (V,3) where the tip physically was.
    joints_rad : (V,6) joints at each touch (URDF convention).
    trajectory : list of (q_rad (6,), label) for the whole program.
    min_clearance_m : smallest distance of any non-tip link to the piece or table over the program.
    """

    touched_base: np.ndarray
    true_touch_base: np.ndarray
    joints_rad: np.ndarray
    trajectory: list = field(repr=False)
    min_clearance_m: float = np.inf


def _tcp_orientation(tool_axis_base: np.ndarray, position_base: np.ndarray) -> np.ndarray:
    """TCP rotation with z along ``tool_axis_base`` and x as close as possible to the radial direction.

    Fixing the roll this way (tool0's x points away from the robot, as at the
    arm's zero pose with the wrist bent down) keeps J4 and J6 near zero and J5
    bent, away from the wrist singularity; a free roll lets the IK drift into it.
    """
    z = tool_axis_base / np.linalg.norm(tool_axis_base)
    ref = np.array([position_base[0], position_base[1], 0.0])
    ref = ref / np.linalg.norm(ref) if np.linalg.norm(ref) > 1e-6 else np.array([1.0, 0.0, 0.0])
    if abs(ref @ z) > 0.95:
        ref = np.array([0.0, 0.0, 1.0])
    x = ref - (ref @ z) * z
    x /= np.linalg.norm(x)
    # z x x, as np.cross computes it (each component a1 b2 - a2 b1 in float64) without its overhead (80 us a call, on
    # some 2000 waypoints a program): the same bits.
    rotation = np.empty((3, 3))
    rotation[:, 0], rotation[:, 2] = x, z
    z0, z1, z2 = z.tolist()
    x0, x1, x2 = x.tolist()
    rotation[:, 1] = (z1 * x2 - z2 * x1, z2 * x0 - z0 * x2, z0 * x1 - z1 * x0)
    return rotation


def _copy(result: TouchResult) -> TouchResult:
    return replace(result, touched_base=result.touched_base.copy(), true_touch_base=result.true_touch_base.copy(), joints_rad=result.joints_rad.copy(),
                   trajectory=[(q.copy(), label) for q, label in result.trajectory])


def touch_vertices(scene: Scene, *, q_start_rad: np.ndarray, options: TouchOptions = TouchOptions(), progress=None) -> TouchResult:
    """Touch every vertex of the scene's target in order (see module docstring); ``progress(k, V)`` after the k-th touch.

    A program already planned in this process for the same scene fingerprint, start and options is handed out again
    (a copy), with the scene's arm left where the program leaves it, as a planned one would be."""
    q_start_rad = np.asarray(q_start_rad, float)
    key = (scene.fingerprint(), q_start_rad.tobytes(), options)
    if key in _PROGRAMS:
        _PROGRAMS.move_to_end(key)
        result = _copy(_PROGRAMS[key])
        scene.set_joints(result.trajectory[-1][0])
        for k in range(len(result.joints_rad)):
            if progress is not None:
                progress(k + 1, len(result.joints_rad))
        return result
    shared = None if _REPLAN[0] else _shared_program_path(key)
    _REPLAN[0] = False
    if shared is not None and shared.is_file():
        with open(shared, "rb") as f:
            _PROGRAMS[key] = pickle.load(f)
        return touch_vertices(scene, q_start_rad=q_start_rad, options=options, progress=progress)  # handed out as above
    result = _plan_touches(scene, q_start_rad=q_start_rad, options=options, progress=progress)
    if shared is not None:
        shared.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(shared, lambda tmp: tmp.write_bytes(pickle.dumps(_copy(result), protocol=5)))
    _PROGRAMS[key] = _copy(result)
    while len(_PROGRAMS) > PROGRAM_CACHE_SIZE:
        _PROGRAMS.popitem(last=False)
    return result


def _plan_touches(scene: Scene, *, q_start_rad: np.ndarray, options: TouchOptions, progress) -> TouchResult:
    """The program itself: every waypoint solved and checked (module docstring)."""
    robot = scene.robot
    base_from_world = invert_transform(scene.world_from_base)
    base_from_target = base_from_world @ scene.world_from_target
    vertices_base = apply_transform(base_from_target, scene.target.vertices_target)
    approach_base = scene.target.approach_target @ base_from_target[:3, :3].T
    top_base = apply_transform(base_from_target, np.array([[0, 0, scene.target.bounds_m()[1][2]]]))[0, 2]
    non_tip = [n for n in scene.link_index if n not in TIP_LINKS and scene._has_collision(n)]

    q = np.asarray(q_start_rad, float).copy()
    trajectory: list[tuple[np.ndarray, str]] = [(q.copy(), "start")]
    min_clear = np.inf

    def go(position_base: np.ndarray, rotation_base: np.ndarray, label: str, *, check: bool = True) -> None:
        nonlocal q, min_clear
        goal = np.eye(4)
        goal[:3, :3] = rotation_base
        goal[:3, 3] = position_base
        res = robot.ik(goal, frame="tcp", reference="base", q0_rad=q, max_restarts=0)
        if not res.converged:
            raise TouchError(f"{label}: no IK solution from q={np.degrees(q).round(1).tolist()} deg (position error {res.position_error_m * 1e3:.3f} mm, axis error {np.degrees(res.rotation_error_rad):.2f} deg)")
        if np.max(np.abs(res.q_rad - q)) > np.radians(30):
            raise TouchError(f"{label}: IK jumped to another branch (joints moved {np.degrees(res.q_rad - q).round(1).tolist()} deg)")
        q = res.q_rad
        scene.set_joints(q)
        trajectory.append((q.copy(), label))
        if check:
            clear = scene.clearance_m(links=non_tip, max_distance_m=0.02)
            worst = min(clear, key=clear.get)
            min_clear = min(min_clear, clear[worst])
            if clear[worst] < CONTACT_CLEARANCE_M:
                raise TouchError(f"{label}: link {worst} comes within {clear[worst] * 1e3:.2f} mm of the piece or table")

    def line(a: np.ndarray, b: np.ndarray, axis_a: np.ndarray, axis_b: np.ndarray, label: str) -> None:
        """Straight TCP path from a to b while the tool axis turns from axis_a to axis_b (slerp)."""
        angle = float(np.arccos(np.clip(axis_a @ axis_b, -1.0, 1.0)))
        n = max(1, int(np.ceil(max(np.linalg.norm(b - a) / options.step_m, angle / np.radians(3.0)))))
        for s in np.linspace(0, 1, n + 1)[1:]:
            if angle > 1e-9:
                axis = (np.sin((1 - s) * angle) * axis_a + np.sin(s * angle) * axis_b) / np.sin(angle)
            else:
                axis = axis_b
            go(a + s * (b - a), _tcp_orientation(axis, a + s * (b - a)), label)

    touched = np.empty_like(vertices_base)
    true_touch = np.empty_like(vertices_base)
    joints = np.empty((len(vertices_base), len(q)))
    for k, (vertex, approach) in enumerate(zip(vertices_base, approach_base)):
        vid = int(scene.target.vertex_ids[k])
        tool_axis = -approach  # tcp z points from the tool body to the tip
        pre = vertex + options.pre_touch_m * approach
        hover = pre.copy()
        hover[2] = max(pre[2], top_base + options.hover_above_m)
        current = robot.fk(q, "tcp", reference="base")
        here_hover = current[:3, 3].copy()
        here_hover[2] = max(here_hover[2], top_base + options.hover_above_m)
        # Leave upward, travel above the piece while turning the tool, come down to the pre-touch point.
        line(current[:3, 3], here_hover, current[:3, 2], current[:3, 2], f"vertex {vid}: lift")
        line(here_hover, hover, current[:3, 2], tool_axis, f"vertex {vid}: transit")
        line(hover, pre, tool_axis, tool_axis, f"vertex {vid}: descend")
        tip_goal = vertex
        line(pre, tip_goal, tool_axis, tool_axis, f"vertex {vid}: approach")
        tip = scene.clearance_m(links=["torch_tip"], max_distance_m=0.02)["torch_tip"]
        if tip > 1e-4:
            raise TouchError(f"vertex {vid}: the tip is {tip * 1e3:.3f} mm from the piece; it did not touch")
        joints[k] = q
        true_touch[k] = robot.fk(q, "tcp", reference="base")[:3, 3]
        touched[k] = true_touch[k]
        trajectory.append((q.copy(), f"vertex {vid}: touch"))
        line(tip_goal, pre, tool_axis, tool_axis, f"vertex {vid}: retract")
        if progress is not None:
            progress(k + 1, len(vertices_base))
    return TouchResult(touched_base=touched, true_touch_base=true_touch, joints_rad=joints, trajectory=trajectory, min_clearance_m=float(min_clear))


def teach_program(scene: Scene, robot_errors, streams: dict, *, progress=None) -> tuple:
    """Run the touching program from the arm's ready pose and touch with the error model: (program, arm, touches).

    ``progress(k, V)`` is called after each of the V vertices is touched."""
    robot = scene.robot
    scene.set_joints(robot.ready_rad)
    program = touch_vertices(scene, q_start_rad=np.asarray(robot.ready_rad), progress=progress)
    arm = make_arm(robot, robot_errors, streams, program.joints_rad)
    touches = touch_with_errors(arm, program.joints_rad, program.true_touch_base, robot_errors, streams)
    return program, arm, touches
