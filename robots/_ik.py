"""Damped least-squares (Levenberg-Marquardt) inverse kinematics.

The solver knows nothing about pinocchio: it is handed a residual function
that returns the task error and its Jacobian, so that the same loop serves
the full 6-DOF task and the 5-DOF task with a free roll about the tool z axis.
"""

from __future__ import annotations

from collections.abc import Callable
import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["IKResult", "solve_ik"]

# Levenberg-Marquardt damping schedule (dimensionless factors; the damping
# itself has units of the squared task Jacobian, m^2 ~ rad^2 for this arm).
DAMPING_DECREASE = 0.1
DAMPING_INCREASE = 10.0
DAMPING_MAX = 1e8  # beyond this the step is nil: the attempt is stuck
DAMPING_MIN = 1e-12  # floor of the adaptive damping, near Gauss-Newton
# An attempt whose squared error does not fall below STALL_RATIO times its
# value STALL_WINDOW iterations earlier sits in a local minimum, usually on a
# joint limit, and is abandoned for a restart.
STALL_WINDOW = 10
STALL_RATIO = 0.9
# Longest step of any joint in one iteration (radians): a trust region that
# keeps the first, far-from-linear steps from jumping into the joint limits.
MAX_STEP_RAD = 0.5
# A joint within this distance of a limit counts as on it (radians).
LIMIT_ATOL_RAD = 1e-12

Residual = Callable[
    [NDArray[np.float64]],
    tuple[NDArray[np.float64], NDArray[np.float64], float, float],
]
"""q_rad (6,) -> (error (k,), d error / d q (k, 6), position_error_m, rotation_error_rad)."""


@dataclass(frozen=True, eq=False)
class IKResult:
    """Outcome of an inverse-kinematics solve.

    Attributes
    ----------
    q_rad : (6,) float array, radians, URDF convention, read-only
        The best joint angles found; always within the joint limits. When
        ``converged`` is False they are the closest attempt, not a solution.
    converged : bool
        True when both errors are within the requested tolerances.
    position_error_m : float
        Distance between the frame origin and the target origin, metres.
    rotation_error_rad : float
        Full task: angle of the rotation from target to frame. Free z
        rotation: angle between the frame's z axis and the target's z axis.
    iterations : int
        Damped least-squares iterations spent, summed over all restarts.
    """

    q_rad: NDArray[np.float64]
    converged: bool
    position_error_m: float
    rotation_error_rad: float
    iterations: int


def _damped_step(
    jacobian: NDArray[np.float64],
    error: NDArray[np.float64],
    damping: float,
    q_rad: NDArray[np.float64],
    lower_rad: NDArray[np.float64],
    upper_rad: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Damped least-squares step, with joints pushing into a limit held fixed.

    Solves ``(J^T J + damping I) step = -J^T error`` over the free joints.
    """
    n = q_rad.shape[0]
    normal = jacobian.T @ jacobian
    normal[np.diag_indices(n)] += damping
    gradient = jacobian.T @ error
    step_rad = -np.linalg.solve(normal, gradient)
    at_lower = q_rad <= lower_rad + LIMIT_ATOL_RAD
    at_upper = q_rad >= upper_rad - LIMIT_ATOL_RAD
    if not (at_lower.any() or at_upper.any()):
        return step_rad
    free = np.ones(n, dtype=bool)
    for _ in range(n):
        blocked = free & ((at_lower & (step_rad < 0.0)) | (at_upper & (step_rad > 0.0)))
        if not blocked.any():
            return step_rad
        free &= ~blocked
        step_rad = np.zeros(n)
        if not free.any():
            return step_rad
        step_rad[free] = -np.linalg.solve(normal[np.ix_(free, free)], gradient[free])
    return step_rad


def solve_ik(
    residual: Residual,
    *,
    q_start_rad: NDArray[np.float64],
    lower_rad: NDArray[np.float64],
    upper_rad: NDArray[np.float64],
    tol_m: float,
    tol_rad: float,
    max_iterations: int,
    damping: float,
    max_restarts: int,
    rng: np.random.Generator,
) -> IKResult:
    """Minimise ``|residual(q)|^2`` within joint limits by Levenberg-Marquardt.

    The damping starts at ``damping`` and adapts within [``DAMPING_MIN``,
    ``DAMPING_MAX``]: times ``DAMPING_DECREASE`` after a step that lowers the
    error, times ``DAMPING_INCREASE`` after one that does not (the step is
    then retried). No joint moves more than ``MAX_STEP_RAD`` per step.
    The first attempt starts at ``q_start_rad``. An attempt that gets stuck
    (damping beyond ``DAMPING_MAX``, or less than ``1 - STALL_RATIO`` progress
    over ``STALL_WINDOW`` iterations) is abandoned, and the next one starts from
    joint angles drawn uniformly within the limits by ``rng``, up to
    ``max_restarts`` times, all within one budget of ``max_iterations``.
    Every trial point is clamped into the limits, and joints already on a
    limit that the step would push further out are held fixed.

    Returns
    -------
    IKResult
        The first attempt that meets both tolerances or, failing that, the
        attempt with the smallest squared error.
    """
    iterations = 0
    best: IKResult | None = None
    best_cost = np.inf
    for attempt in range(max_restarts + 1):
        if attempt == 0:
            q_rad = np.clip(q_start_rad, lower_rad, upper_rad)
        else:
            q_rad = rng.uniform(lower_rad, upper_rad)
        error, jacobian, position_error_m, rotation_error_rad = residual(q_rad)
        cost = float(error @ error)
        damping_now = damping
        window_cost, window_start = cost, iterations
        while iterations < max_iterations and not (
            position_error_m <= tol_m and rotation_error_rad <= tol_rad
        ):
            iterations += 1
            step_rad = _damped_step(jacobian, error, damping_now, q_rad, lower_rad, upper_rad)
            longest_rad = float(np.max(np.abs(step_rad)))
            if longest_rad > MAX_STEP_RAD:
                step_rad *= MAX_STEP_RAD / longest_rad
            q_trial_rad = np.clip(q_rad + step_rad, lower_rad, upper_rad)
            trial = residual(q_trial_rad)
            trial_cost = float(trial[0] @ trial[0])
            if trial_cost < cost:
                q_rad, cost = q_trial_rad, trial_cost
                error, jacobian, position_error_m, rotation_error_rad = trial
                damping_now = max(damping_now * DAMPING_DECREASE, DAMPING_MIN)
            else:
                damping_now *= DAMPING_INCREASE
                if damping_now > DAMPING_MAX:
                    break
            if iterations - window_start >= STALL_WINDOW:
                if cost > STALL_RATIO * window_cost:
                    break
                window_cost, window_start = cost, iterations
        converged = position_error_m <= tol_m and rotation_error_rad <= tol_rad
        if converged or cost < best_cost:
            best_cost = cost
            best = IKResult(
                q_rad=_read_only(q_rad),
                converged=converged,
                position_error_m=position_error_m,
                rotation_error_rad=rotation_error_rad,
                iterations=iterations,
            )
        if converged or iterations >= max_iterations:
            break
    assert best is not None
    return dataclasses.replace(best, iterations=iterations)  # the whole budget spent


def _read_only(array: NDArray[np.float64]) -> NDArray[np.float64]:
    copy = np.array(array, dtype=np.float64)
    copy.setflags(write=False)
    return copy
