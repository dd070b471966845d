"""The touching program is planned once per world: a program handed out again is the planned one, bit for bit, and
any change of the world (where the target stands, the arm's model) plans anew."""

from __future__ import annotations

import numpy as np

import calib
import sim.cell.touch as touch
from robots import load_robot
from sim.cell.scene import Scene, TargetPlacement


def _same(a: touch.TouchResult, b: touch.TouchResult) -> bool:
    return (np.array_equal(a.touched_base, b.touched_base) and np.array_equal(a.true_touch_base, b.true_touch_base)
            and np.array_equal(a.joints_rad, b.joints_rad) and a.min_clearance_m == b.min_clearance_m
            and len(a.trajectory) == len(b.trajectory)
            and all(np.array_equal(qa, qb) and la == lb for (qa, la), (qb, lb) in zip(a.trajectory, b.trajectory)))


def test_a_program_handed_out_again_is_the_planned_one_and_a_changed_world_plans_anew(monkeypatch) -> None:
    monkeypatch.setattr(touch, "_PROGRAMS", type(touch._PROGRAMS)())
    monkeypatch.delenv(touch.PROGRAM_CACHE_ENV, raising=False)  # this process's programs only (the shared folder: below)
    robot = load_robot("lrmate200id")
    target = calib.load_target()
    q0 = np.asarray(robot.ready_rad)
    with Scene(robot, target, TargetPlacement()) as scene:
        first = touch.touch_vertices(scene, q_start_rad=q0)  # an empty cache: planned
        scene.set_joints(q0)
        calls = []
        again = touch.touch_vertices(scene, q_start_rad=q0, progress=lambda k, n: calls.append((k, n)))
        assert np.array_equal(scene.joints(), again.trajectory[-1][0])  # the arm where the program leaves it
        key = scene.fingerprint()
    assert _same(first, again)
    assert calls == [(k, 15) for k in range(1, 16)]
    assert len(touch._PROGRAMS) == 1
    again.joints_rad[0] += 1.0  # a copy: the kept program does not change
    with Scene(robot, target, TargetPlacement()) as scene:
        assert scene.fingerprint() == key
        assert _same(touch.touch_vertices(scene, q_start_rad=q0), first)
    moved = TargetPlacement(center_xy_m=(0.51, -0.10))
    with Scene(robot, target, moved) as scene:
        assert scene.fingerprint() != key
        other = touch.touch_vertices(scene, q_start_rad=q0)
    assert len(touch._PROGRAMS) == 2
    np.testing.assert_allclose(other.touched_base, first.touched_base + [0.01, 0.0, 0.0], atol=1e-9)  # planned anew: the corners moved 10 mm
    bent = load_robot("lrmate200id")
    bent.model.jointPlacements[3].translation = bent.model.jointPlacements[3].translation + np.array([1e-6, 0.0, 0.0])
    with Scene(bent, target, TargetPlacement()) as scene:
        assert scene.fingerprint() != key  # an arm changed in memory, not in its URDF, is another world


def test_processes_sharing_a_folder_plan_a_program_once_and_read_the_planned_one(monkeypatch, tmp_path) -> None:
    """With ``CUBECAL_PROGRAM_CACHE`` set, a program planned in one process is read by another (here: this process with
    its memory emptied, and the planner replaced by one that fails), bit for bit; another world is not read from it, and
    ``forget_programs`` plans anew although the folder has the program."""
    monkeypatch.setattr(touch, "_PROGRAMS", type(touch._PROGRAMS)())
    monkeypatch.setenv(touch.PROGRAM_CACHE_ENV, str(tmp_path / "programs"))
    robot = load_robot("lrmate200id")
    target = calib.load_target()
    q0 = np.asarray(robot.ready_rad)
    with Scene(robot, target, TargetPlacement()) as scene:
        planned = touch.touch_vertices(scene, q_start_rad=q0)
    files = list((tmp_path / "programs").glob("program-*.pkl"))
    assert len(files) == 1
    touch._PROGRAMS.clear()  # another process: nothing in memory
    plan = touch._plan_touches
    monkeypatch.setattr(touch, "_plan_touches", lambda *a, **k: (_ for _ in ()).throw(AssertionError("planned again")))
    with Scene(robot, target, TargetPlacement()) as scene:
        read = touch.touch_vertices(scene, q_start_rad=q0)
        assert np.array_equal(scene.joints(), read.trajectory[-1][0])
    assert _same(read, planned)
    with Scene(robot, target, TargetPlacement(center_xy_m=(0.51, -0.10))) as scene:  # another world: not the file's
        try:
            touch.touch_vertices(scene, q_start_rad=q0)
            raise RuntimeError("the moved target's program was read from the folder")
        except AssertionError as exc:
            assert "planned again" in str(exc)
    monkeypatch.setattr(touch, "_plan_touches", plan)
    calls = []
    monkeypatch.setattr(touch, "_plan_touches", lambda *a, **k: calls.append(1) or plan(*a, **k))
    touch.forget_programs()
    with Scene(robot, target, TargetPlacement()) as scene:
        assert _same(touch.touch_vertices(scene, q_start_rad=q0), planned)
    assert calls == [1]  # planned anew after forget_programs, the folder's file notwithstanding
