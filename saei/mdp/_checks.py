"""What every part of :mod:`saei.mdp` checks its input with, and its array types.

Each check raises the error a user sees: ``TypeError`` for a wrong type,
``ValueError`` for a wrong value, naming the first offending entry.
"""

from __future__ import annotations

import numbers

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Tolerance on ``|sum - 1|`` for every probability vector :mod:`saei.mdp` accepts.
PROBABILITY_ATOL = 1e-8
#: Relative margin a policy-iteration step must beat to count as an improvement;
#: it absorbs the rounding of the linear solve so ties do not cycle.
IMPROVEMENT_RTOL = 1e-10


def _index(idx: tuple[int, ...]) -> str:
    return ", ".join(str(i) for i in idx)


def _first(mask: NDArray[np.bool_]) -> tuple[int, ...]:
    return tuple(int(i) for i in np.argwhere(mask)[0])


def as_real_array(value: ArrayLike, name: str) -> FloatArray:
    array = np.asarray(value)
    if array.dtype.kind not in "iuf":
        raise TypeError(f"{name} must be an array of real numbers, received dtype {array.dtype}")
    return np.array(array, dtype=np.float64)


def check_finite(array: FloatArray, name: str) -> None:
    bad = ~np.isfinite(array)
    if bad.any():
        idx = _first(bad)
        raise ValueError(f"{name}[{_index(idx)}] = {array[idx]}, expected a finite number")


def check_shape(array: FloatArray, shape: tuple[int, ...], name: str) -> None:
    if array.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, received shape {array.shape}")


def check_simplex_rows(array: FloatArray, name: str) -> None:
    """Raise ValueError naming the first entry or row that is not a probability vector."""
    check_finite(array, name)
    negative = array < 0
    if negative.any():
        idx = _first(negative)
        raise ValueError(f"{name}[{_index(idx)}] = {array[idx]}, expected a probability >= 0")
    sums = array.sum(axis=-1)
    bad = np.abs(sums - 1.0) > PROBABILITY_ATOL
    if bad.any():
        idx = _first(bad)
        row = f"{name}[{_index(idx)}, :]" if idx else name
        raise ValueError(
            f"{row} sums to {float(sums[idx])!r}, expected 1 (tolerance {PROBABILITY_ATOL})"
        )


def simplex_rows(value: ArrayLike, shape: tuple[int, ...], name: str) -> FloatArray:
    array = as_real_array(value, name)
    check_shape(array, shape, name)
    check_simplex_rows(array, name)
    return array


def check_gamma(gamma: object) -> float:
    if isinstance(gamma, bool) or not isinstance(gamma, numbers.Real):
        raise TypeError(f"gamma must be a real number, received {gamma!r}")
    if not 0.0 <= float(gamma) <= 1.0:
        raise ValueError(f"gamma must be in [0, 1], received {gamma!r}")
    return float(gamma)


def check_tol(tol: object) -> None:
    if isinstance(tol, bool) or not isinstance(tol, numbers.Real):
        raise TypeError(f"tol must be a real number, received {tol!r}")
    if not (np.isfinite(float(tol)) and float(tol) > 0):
        raise ValueError(f"tol must be finite and > 0, received {tol!r}")


def check_iterations(max_iterations: object) -> None:
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, numbers.Integral):
        raise TypeError(f"max_iterations must be an integer, received {max_iterations!r}")
    if max_iterations < 1:
        raise ValueError(f"max_iterations must be >= 1, received {max_iterations!r}")


def check_state(state: object, n_states: int) -> int:
    if isinstance(state, bool) or not isinstance(state, numbers.Integral):
        raise TypeError(f"state must be an integer, received {state!r}")
    if not 0 <= int(state) < n_states:
        raise ValueError(f"state must be in [0, {n_states}), received {state!r}")
    return int(state)


def read_only(array: FloatArray) -> FloatArray:
    array.setflags(write=False)
    return array


def one_hot(indices: IntArray, n: int) -> FloatArray:
    return np.eye(n, dtype=np.float64)[indices]


def uniform(rows: int, n: int) -> FloatArray:
    return np.full((rows, n), 1.0 / n)
