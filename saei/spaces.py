"""The shape of a task's discrete action space, seen from the simplex side.

A ``Discrete(n, start=s)`` space is one simplex block of ``n`` entries; a
``MultiDiscrete(nvec)`` space is one block per component, concatenated. An
:class:`ActionLayout` records those blocks and converts chosen indices back to
task actions exactly as the task's space defines them.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any, Final

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from saei.simplex import positive_finite

__all__ = ["ActionLayout", "symmetric_bounds"]


@dataclass(frozen=True)
class ActionLayout:
    """Simplex blocks of a ``Discrete`` or ``MultiDiscrete`` action space.

    Args:
        space: the task's action space.
        sizes: the number of actions of each component (one block each).
        starts: the smallest action of each component (``start`` of the space).

    Example:
        >>> layout = ActionLayout.from_space(spaces.Discrete(3, start=-1))
        >>> layout.size, layout.to_task_action(np.array([2]))
        (3, 1)
        >>> layout = ActionLayout.from_space(spaces.MultiDiscrete([2, 3]))
        >>> layout.size, layout.offsets
        (5, (0, 2, 5))
    """

    space: spaces.Discrete | spaces.MultiDiscrete
    sizes: tuple[int, ...]
    starts: tuple[int, ...]

    @classmethod
    def from_space(cls, space: Any) -> ActionLayout:
        """Reads the layout of ``space``; any other space raises ``TypeError``.

        A ``MultiDiscrete`` space without components raises ``ValueError``.
        """
        if isinstance(space, spaces.Discrete):
            return cls(space, (int(space.n),), (int(space.start),))
        if isinstance(space, spaces.MultiDiscrete):
            sizes = tuple(int(n) for n in np.asarray(space.nvec).ravel())
            starts = tuple(int(s) for s in np.asarray(space.start).ravel())
            if not sizes:
                raise ValueError(
                    f"surrogate wrappers need at least one action component, received {space!r} "
                    "(no components: there is no action to sample)"
                )
            return cls(space, sizes, starts)
        raise TypeError(
            f"surrogate wrappers need a Discrete or MultiDiscrete action space, received {space!r}"
        )

    @property
    def size(self) -> int:
        """Length of the surrogate action: the sum of the block sizes."""
        return sum(self.sizes)

    @cached_property
    def offsets(self) -> tuple[int, ...]:
        """Where each block starts in the surrogate action, and where the last ends."""
        return tuple(int(o) for o in np.concatenate([[0], np.cumsum(self.sizes)]))

    @property
    def is_discrete(self) -> bool:
        """Whether the task space is ``Discrete`` (a single block)."""
        return isinstance(self.space, spaces.Discrete)

    def surrogate_space(self, low: float = 0.0, high: float = 1.0) -> spaces.Box:
        """The agent's action space: ``Box(low, high, (size,), float32)``."""
        return spaces.Box(low, high, (self.size,), np.float32)

    def to_task_action(self, indices: NDArray[np.int64]) -> Any:
        """Task action(s) from per-block indices of shape ``(..., blocks)``.

        ``Discrete`` gives a Python ``int`` (or an int64 array for a batch);
        ``MultiDiscrete`` gives an array in the space's dtype and shape.
        """
        if self.is_discrete:
            value = indices[..., 0] + self.starts[0]
            return int(value) if value.ndim == 0 else value.astype(np.int64, copy=False)
        space = self.space
        assert isinstance(space, spaces.MultiDiscrete)
        actions = indices + np.asarray(self.starts)
        return actions.reshape(indices.shape[:-1] + space.nvec.shape).astype(space.dtype)


#: The float32 range a logit box's half-width must lie in: below it float32
#: rounds towards 0 (1e-50 gives ``Box(-0.0, 0.0)``), above it to ``inf``.
_FLOAT32_NORMAL: Final = (float(np.finfo(np.float32).tiny), float(np.finfo(np.float32).max))


def symmetric_bounds(bound: float) -> tuple[float, float]:
    """``(-bound, bound)`` for a float32 logit action box, or ``ValueError``.

    ``bound`` must be a positive finite real within float32's normal range,
    so that the box neither collapses to a point nor becomes unbounded.

    Example:
        >>> symmetric_bounds(5)
        (-5.0, 5.0)
        >>> symmetric_bounds(-1.0)
        Traceback (most recent call last):
        ...
        ValueError: bound must be a positive finite float, received -1.0
        >>> symmetric_bounds(1e39)
        Traceback (most recent call last):
        ...
        ValueError: bound must be a positive finite float within float32's normal range ...
    """
    half_width = positive_finite(bound, "bound")
    smallest, largest = _FLOAT32_NORMAL
    if not smallest <= half_width <= largest:
        raise ValueError(
            "bound must be a positive finite float within float32's normal range "
            f"[{np.float32(smallest)!s}, {np.float32(largest)!s}] (the action box is float32), "
            f"received {bound!r}"
        )
    return -half_width, half_width
