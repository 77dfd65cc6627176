"""Exploration schedules."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class LinearSchedule:
    """Linear from ``start`` to ``end`` over ``duration`` steps (0: at once), then ``end``.

    Example:
        >>> eps = LinearSchedule(1.0, 0.02, 100_000)  # the paper's epsilon
        >>> eps(0), eps(50_000), eps(100_000), eps(10**7)
        (1.0, 0.51, 0.02, 0.02)
    """

    start: float
    end: float
    duration: int

    def __call__(self, step: int) -> float:
        if self.duration <= 0 or step >= self.duration:
            return self.end
        return self.start + (self.end - self.start) * (step / self.duration)


def epsilon_mix(probs, eps: float):  # type: ignore[no-untyped-def]
    """Epsilon-greedy on the simplex: ``(1 - eps) * p + eps / n`` (NumPy or torch, last axis).

    Example:
        >>> import numpy as np
        >>> epsilon_mix(np.array([1.0, 0.0, 0.0, 0.0]), 0.2).tolist()
        [0.8500000000000001, 0.05, 0.05, 0.05]
    """
    return probs * (1.0 - eps) + eps / probs.shape[-1]
