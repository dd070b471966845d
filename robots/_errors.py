"""Domain exceptions of the ``robots`` package."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from robots._ik import IKResult

__all__ = ["IKError"]


class IKError(RuntimeError):
    """Inverse kinematics found no joint angles within tolerance.

    Parameters
    ----------
    message : str
        What was asked and how close the best attempt came.
    result : IKResult
        The best attempt, for callers that want to inspect it.
    """

    def __init__(self, message: str, *, result: IKResult) -> None:
        super().__init__(message)
        self.result = result
