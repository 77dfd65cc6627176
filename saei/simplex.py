"""From an agent's continuous action to a probability vector.

Every surrogate wrapper turns what the agent emits into a point of the
probability simplex before it samples. This module holds those maps and the
validation in front of them, batched over leading axes (a single action is a
batch of none), in NumPy:

* :func:`as_finite_array` rejects anything that is not a finite numeric array
  of the expected shape (``ValueError`` naming the value received);
* :func:`normalize` maps finite vectors onto the simplex (``"sum"``,
  ``"project"``, ``"strict"``), :func:`softmax` maps logits;
* :func:`mask_probabilities` removes the mass of illegal actions;
* :class:`SimplexNormalization` and :class:`TemperedSoftmax` bundle a map with
  a pure-Python fast path for the common single-env case, which the samplers in
  :mod:`saei.sampling` use on the hot path.
"""

from __future__ import annotations

import math
import numbers
from typing import Any, Final, Literal, Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "NORMALIZATIONS",
    "Normalization",
    "ProbabilityMap",
    "SimplexNormalization",
    "TemperedSoftmax",
    "as_finite_array",
    "validated",
    "mask_columns",
    "mask_probabilities",
    "mask_values",
    "normalize",
    "positive_finite",
    "project_onto_simplex",
    "softmax",
    "strict_tolerance",
]

Normalization = Literal["sum", "project", "strict"]
NORMALIZATIONS: Final = ("sum", "project", "strict")
#: The float formats :func:`strict_tolerance` recognises, narrowest first.
_PRECISIONS: Final = (np.float16, np.float32, np.float64)

FloatArray = NDArray[np.float64]
_INF: Final = math.inf
#: Dtypes whose ``tolist()`` gives Python floats equal to the float64 values:
#: the only input the pure-Python fast paths take.
_FAST_DTYPES: Final = frozenset(np.dtype(t) for t in (np.float64, np.float32, np.float16))


def positive_finite(value: Any, name: str) -> float:
    """``value`` as a float if it is a positive finite real number, else ``ValueError``.

    Any real number is accepted (``int``, ``float``, NumPy scalars such as
    ``np.float32(0.5)`` or ``np.int64(5)``); ``bool`` is not a number here.

    Example:
        >>> positive_finite(np.float32(0.5), "temperature")
        0.5
        >>> positive_finite(True, "bound")
        Traceback (most recent call last):
        ...
        ValueError: bound must be a positive finite float, received True
    """
    real = isinstance(value, numbers.Real) and not isinstance(value, bool)
    if not (real and 0.0 < float(value) < _INF):
        raise ValueError(f"{name} must be a positive finite float, received {value!r}")
    return float(value)


def validated(action: Any, shape: tuple[int, ...]) -> NDArray[Any]:
    """``action`` as a finite real array of ``shape``, or ``ValueError``.

    The check behind :func:`as_finite_array`, without the float64 copy, for
    callers that convert while changing layout. The dtype is kept when every
    value converts to float64 exactly (bool, integer, float16/32/64); wider
    floats are cast to float64 first, and finiteness is checked after the cast.
    An object array (what NumPy makes of ``[10**400, 1]`` or ``[0.5, None]``)
    is read entry by entry: each must be a real number (``numbers.Real``, so
    not a string, ``None``, a complex or a ``Decimal``) that float64 can hold.
    Whatever ``np.asarray`` cannot convert (a torch tensor that requires grad,
    a ragged list) is refused with the reason.
    """
    try:
        array = np.asarray(action)
    except Exception as error:  # e.g. a torch tensor that requires grad
        raise ValueError(
            f"surrogate action must be a numeric array of shape {shape}, "
            f"received {action!r} ({type(error).__name__}: {error})"
        ) from None
    if array.dtype.kind == "O":
        array = _real_object_entries(array, action, shape)
    elif array.dtype.kind not in "biuf":
        raise ValueError(
            f"surrogate action must be a real numeric array of shape {shape}, "
            f"received {action!r} (dtype {array.dtype})"
        )
    if array.shape != shape:
        raise ValueError(
            f"surrogate action must have shape {shape}, received {action!r} of shape {array.shape}"
        )
    if array.dtype.kind == "f" and array.dtype.itemsize > 8:
        # Wider than float64 (longdouble): finiteness is checked on what the
        # maps compute with, so 1e400 is refused rather than becoming inf.
        with np.errstate(over="ignore"):
            array = array.astype(np.float64)
    if array.dtype.kind == "f" and not np.isfinite(array).all():
        raise ValueError(f"surrogate action must be finite, received {action!r}")
    return array


def _real_object_entries(array: NDArray[Any], action: Any, shape: tuple[int, ...]) -> FloatArray:
    """The float64 values of an object array whose entries are all real numbers."""
    entries = array.ravel().tolist()
    for entry in entries:
        if not isinstance(entry, numbers.Real):
            raise ValueError(
                f"surrogate action must be a real numeric array of shape {shape}, "
                f"received {action!r} (entry {entry!r} of type {type(entry).__name__} "
                "is not a real number)"
            )
    try:
        values = [float(entry) for entry in entries]
    except OverflowError:
        raise ValueError(
            f"surrogate action must be finite, received {action!r} (an entry is too "
            "large for float64)"
        ) from None
    return np.array(values, dtype=np.float64).reshape(array.shape)


def as_finite_array(action: Any, shape: tuple[int, ...]) -> FloatArray:
    """Returns ``action`` as a float64 array of ``shape``, or raises ``ValueError``.

    Accepts anything NumPy reads as a real numeric array (lists, tuples,
    arrays of any real dtype). Ragged or non-numeric input, a wrong shape,
    NaN and infinities are refused with the received value in the message.

    Args:
        action: the candidate action.
        shape: the exact shape expected, e.g. ``(n,)`` or ``(num_envs, n)``.

    Returns:
        A float64 array (``action`` itself when no conversion is needed).

    Example:
        >>> as_finite_array([0.25, 0.75], (2,))
        array([0.25, 0.75])
        >>> as_finite_array([0.5, float("nan")], (2,))
        Traceback (most recent call last):
        ...
        ValueError: surrogate action must be finite, received [0.5, nan]
    """
    return validated(action, shape).astype(np.float64, copy=False)


# The kernels below work on "columns": the action axis first, shape (n, *batch).
# Reductions over a short leading axis of a contiguous array are vectorised over
# the batch, several times faster in NumPy than over a short trailing axis.
#
# One rule, bit for bit, whatever the input type or layout: every sum over the
# action axis is the left-to-right sum of _ordered_sum (NumPy's ``sum`` of a 1-D
# array is pairwise, of a 2-D array along axis 0 it is not, and Python's ``sum``
# is compensated from 3.12 on), and every other step is elementwise or exact.
# A single action (n,), a batch (n, batch) and the pure-Python fast paths of
# SimplexNormalization and TemperedSoftmax therefore give the same bits.
# Results are nonnegative with +0.0 for no mass (``+ 0.0`` turns -0.0 into 0.0).


def _ordered_sum(w: FloatArray) -> FloatArray:
    """``w[0] + w[1] + ... + w[n-1]`` in that order (over the action axis)."""
    total: FloatArray = w[0].copy()
    for row in w[1:]:
        total += row
    return total


def _sum_columns(x: FloatArray) -> FloatArray:
    weights = np.maximum(x, 0.0)
    weights += 0.0
    with np.errstate(over="ignore"):
        total = _ordered_sum(weights)
    if not np.isfinite(total).all():
        # The sum overflowed (entries near 1e308): rescale by the maximum first.
        peak = weights.max(axis=0)
        weights = weights / np.where(peak > 0.0, peak, 1.0)
        total = _ordered_sum(weights)
    empty = total <= 0.0
    if empty.any():  # no positive entry: uniform
        weights = np.where(empty, 1.0, weights)
        total = np.where(empty, float(x.shape[0]), total)
    result: FloatArray = np.divide(weights, total, out=weights)
    return result


def _project_columns(x: FloatArray) -> FloatArray:
    # Shift-invariant, and entries more than 1 below the maximum get no mass:
    # shifting and clipping first keeps any finite input free of overflow.
    with np.errstate(over="ignore", invalid="ignore"):
        z = np.maximum(x - x.max(axis=0), -1.0)
    descending = -np.sort(-z, axis=0)
    excess = np.cumsum(descending, axis=0) - 1.0
    ranks = np.arange(1, x.shape[0] + 1, dtype=np.float64).reshape((-1,) + (1,) * (x.ndim - 1))
    support = (descending - excess / ranks > 0.0).sum(axis=0, keepdims=True)
    threshold = np.take_along_axis(excess, support - 1, axis=0)[0] / support[0]
    result: FloatArray = np.maximum(z - threshold, 0.0)
    result += 0.0
    return result


def strict_tolerance(x: FloatArray) -> FloatArray:
    """The tolerance of ``normalization="strict"`` for each column of ``x``, ``(n, *batch)``.

    ``n * eps`` of the narrowest float format (float16, float32, float64)
    that holds every entry of the column exactly: a probability vector
    computed in precision ``eps`` (``w / sum(w)``) misses a sum of 1 by at
    most about ``n * eps / 2``, so this accepts what a float16 or float32 agent
    emits (also when handed over as float64 or a list) and is as tight as the
    values allow. It depends on the values only, never on the container.

    Example:
        >>> p16 = np.array([0.1, 0.2, 0.7], dtype=np.float16).astype(np.float64)
        >>> float(strict_tolerance(p16)) == 3 * float(np.finfo(np.float16).eps)
        True
        >>> float(strict_tolerance(np.array([0.1, 0.2, 0.7]))) == 3 * float(np.finfo(float).eps)
        True
    """
    eps = np.full(x.shape[1:], float(np.finfo(np.float64).eps))
    with np.errstate(over="ignore", invalid="ignore"):
        for precision in _PRECISIONS[1::-1]:  # float32, then float16 overrides
            exact = (x.astype(precision) == x).all(axis=0)
            eps = np.where(exact, float(np.finfo(precision).eps), eps)
    tolerance: FloatArray = x.shape[0] * eps
    return tolerance


def _strict_columns(x: FloatArray) -> FloatArray:
    with np.errstate(over="ignore"):
        sums = _ordered_sum(x)
    tolerance = strict_tolerance(x)
    if (x < -tolerance).any() or not (np.abs(sums - 1.0) <= tolerance).all():
        raise ValueError(
            "normalization='strict' expects a probability vector (entries >= 0 "
            "summing to 1 within n * eps of their float format), received "
            f"{np.moveaxis(x, 0, -1)} with sum {sums} (tolerance {tolerance})"
        )
    weights = np.maximum(x, 0.0)
    weights += 0.0
    result: FloatArray = np.divide(weights, _ordered_sum(weights), out=weights)
    return result


def _softmax_columns(x: FloatArray, temperature: float) -> FloatArray:
    with np.errstate(over="ignore"):
        weights = np.exp((x - x.max(axis=0)) / temperature)
    result: FloatArray = np.divide(weights, _ordered_sum(weights), out=weights)
    return result


def mask_columns(probs: FloatArray, allowed: NDArray[np.bool_]) -> FloatArray:
    """:func:`mask_probabilities` for arrays laid out action-axis first, ``(n, *batch)``."""
    weights = np.where(allowed, probs, 0.0)
    total = _ordered_sum(weights)
    no_mass = total <= 0.0
    if no_mass.any():
        count = allowed.sum(axis=0)
        weights = np.where(no_mass, allowed.astype(np.float64), weights)
        total = np.where(no_mass, count, total)
        nothing_allowed = count == 0
        weights = np.where(nothing_allowed, probs, weights)
        total = np.where(nothing_allowed, 1.0, total)
    result: FloatArray = weights / total
    return result


def mask_values(probs: list[float], allowed: list[bool]) -> list[float]:
    """:func:`mask_columns` of one probability vector in pure Python, with the same bits.

    Args:
        probs: a probability vector.
        allowed: one flag per action, at least one ``True`` (a validated mask).

    Example:
        >>> mask_values([0.5, 0.25, 0.25], [False, True, True])
        [0.0, 0.5, 0.5]
        >>> mask_values([1.0, 0.0, 0.0], [False, True, True])
        [0.0, 0.5, 0.5]
    """
    weights = []
    total = 0.0
    for p, ok in zip(probs, allowed, strict=True):
        weight = p if ok else 0.0
        weights.append(weight)
        total += weight  # left to right, as _ordered_sum
    if total <= 0.0:  # the allowed actions carry no mass: uniform over them
        weights = [1.0 if ok else 0.0 for ok in allowed]
        total = float(sum(allowed))
    masked = []
    for weight in weights:
        masked.append(weight / total)
    return masked


_NORMALIZERS: Final = {"sum": _sum_columns, "project": _project_columns, "strict": _strict_columns}


def _by_rows(kernel: Any, x: FloatArray, *args: Any) -> FloatArray:
    """Applies a column kernel to rows ``(..., n)``."""
    result: FloatArray = np.moveaxis(kernel(np.moveaxis(x, -1, 0), *args), 0, -1)
    return result


def project_onto_simplex(x: FloatArray) -> FloatArray:
    """Euclidean projection of each row of ``x`` onto the probability simplex.

    The sort-based algorithm of Held, Wolfe and Crowder (see Condat, 2016).
    Finite inputs of any magnitude are projected without overflow.

    Args:
        x: finite values, shape ``(..., n)``.

    Returns:
        The closest point of the simplex to each row, same shape.

    Example:
        >>> project_onto_simplex(np.array([0.5, 0.9, -2.0]))
        array([0.3, 0.7, 0. ])
    """
    return _by_rows(_project_columns, x)


def normalize(x: FloatArray, mode: Normalization = "sum") -> FloatArray:
    """Maps finite vectors (rows of ``x``) onto the probability simplex.

    Modes:

    * ``"sum"``: negative entries are clipped to 0, then the vector is divided
      by its sum; a vector with no positive entry becomes uniform. Entries near
      the float64 maximum are rescaled first, so the sum never overflows.
    * ``"project"``: the Euclidean projection onto the simplex.
    * ``"strict"``: the input must already be a probability vector (entries
      ``>= -tol``, sum within ``tol`` of 1, ``tol`` from
      :func:`strict_tolerance`: ``n * eps`` of the narrowest float format
      holding the entries), else ``ValueError``; it is then clipped and
      renormalised to remove rounding.

    Args:
        x: finite values, shape ``(..., n)`` (validate with :func:`as_finite_array`).
        mode: one of :data:`NORMALIZATIONS`.

    Returns:
        Probability vectors, same shape as ``x``.

    Example:
        >>> normalize(np.array([2.0, -1.0, 6.0]))
        array([0.25, 0.  , 0.75])
        >>> normalize(np.array([0.0, 0.0]))
        array([0.5, 0.5])
    """
    if mode not in _NORMALIZERS:
        raise ValueError(f"normalization must be one of {NORMALIZATIONS}, received {mode!r}")
    return _by_rows(_NORMALIZERS[mode], x)


def softmax(x: FloatArray, temperature: float = 1.0) -> FloatArray:
    """Softmax of each row of ``x / temperature``, stable for any finite input.

    Args:
        x: finite logits, shape ``(..., n)``.
        temperature: a positive float; lower is greedier.

    Returns:
        Probability vectors, same shape as ``x``.

    Example:
        >>> softmax(np.array([0.0, np.log(3.0)]))
        array([0.25, 0.75])
    """
    return _by_rows(_softmax_columns, x, temperature)


def mask_probabilities(probs: FloatArray, mask: Any) -> FloatArray:
    """Removes the mass of masked actions and renormalises.

    ``mask`` follows Gymnasium's ``info["action_mask"]`` convention: nonzero
    (or ``True``) marks an allowed action. Where the allowed actions carry no
    mass, the result is uniform over them; a row whose mask allows nothing is
    left unchanged (there is no legal choice to prefer).

    Args:
        probs: probability vectors, shape ``(..., n)``.
        mask: allowed actions, broadcastable to ``probs``.

    Returns:
        Probability vectors supported on the allowed actions.

    Example:
        >>> mask_probabilities(np.array([0.5, 0.25, 0.25]), np.array([0, 1, 1], dtype=np.int8))
        array([0. , 0.5, 0.5])
        >>> mask_probabilities(np.array([1.0, 0.0, 0.0]), np.array([0, 1, 1], dtype=np.int8))
        array([0. , 0.5, 0.5])
    """
    allowed = np.broadcast_to(np.asarray(mask) != 0, probs.shape)
    return _by_rows(mask_columns, probs, np.moveaxis(allowed, -1, 0))


class ProbabilityMap(Protocol):
    """How a wrapper turns an agent's action into probabilities.

    ``columns`` maps validated actions laid out action-axis first, shape
    ``(n, *batch)``; ``fast`` tries a pure-Python shortcut for one raw action
    of length ``n`` and returns ``None`` whenever the full path (validation
    included) must run.
    """

    def columns(self, x: FloatArray) -> FloatArray:
        """Probabilities of validated, finite actions ``x`` of shape ``(n, *batch)``."""
        ...

    def fast(self, action: Any, n: int) -> list[float] | None:
        """Probabilities of one common-case action, or ``None``."""
        ...

    def binary(self, x: FloatArray) -> FloatArray:
        """Inputs ``(..., 2)`` whose probabilities are those of a 0 and a 1 for ``x``."""
        ...


class SimplexNormalization:
    """The :func:`normalize` map, with a fast path for ``"sum"``.

    Args:
        mode: one of :data:`NORMALIZATIONS`.

    Example:
        >>> SimplexNormalization("sum").fast(np.array([1.0, 3.0]), 2)
        [0.25, 0.75]
        >>> SimplexNormalization("median")
        Traceback (most recent call last):
        ...
        ValueError: normalization must be one of ('sum', 'project', 'strict'), received 'median'
    """

    def __init__(self, mode: Normalization = "sum") -> None:
        if mode not in NORMALIZATIONS:
            raise ValueError(f"normalization must be one of {NORMALIZATIONS}, received {mode!r}")
        self.mode: Normalization = mode

    def columns(self, x: FloatArray) -> FloatArray:
        """Normalises validated actions of shape ``(n, *batch)`` with this mode."""
        return _NORMALIZERS[self.mode](x)

    def fast(self, action: Any, n: int) -> list[float] | None:
        """``"sum"`` of a non-negative float ndarray with a finite positive sum."""
        if self.mode != "sum":
            return None
        # The guard of both fast paths, inline: a helper's call would cost more than it does.
        if (
            type(action) is not np.ndarray
            or action.dtype not in _FAST_DTYPES
            or action.shape != (n,)
        ):
            return None
        values: list[float] = action.tolist()
        # One pass finds a negative entry and sums left to right, as _ordered_sum.
        total = 0.0
        for value in values:
            if value < 0.0:
                return None
            total += value
        # With no negative entry, a finite positive sum rules out NaN and inf.
        if not 0.0 < total < _INF:
            return None
        # Plain loops: on CPython 3.11 a comprehension's own frame (and min()) cost
        # more than the arithmetic of a short vector.
        probs = []
        for value in values:
            probs.append((value + 0.0) / total)
        return probs

    def binary(self, x: FloatArray) -> FloatArray:
        """``[1 - x, x]`` along a new last axis: ``x`` is the probability of a 1.

        Example:
            >>> SimplexNormalization().binary(np.array([0.25, 1.5]))
            array([[ 0.75,  0.25],
                   [-0.5 ,  1.5 ]])
        """
        return np.stack([1.0 - x, x], axis=-1)


class TemperedSoftmax:
    """The :func:`softmax` map at a fixed temperature, with a fast path.

    Args:
        temperature: a positive finite float.

    Example:
        >>> TemperedSoftmax(1.0).fast(np.array([0.0, 0.0]), 2)
        [0.5, 0.5]
        >>> TemperedSoftmax(0.0)
        Traceback (most recent call last):
        ...
        ValueError: temperature must be a positive finite float, received 0.0
    """

    def __init__(self, temperature: float = 1.0) -> None:
        self.temperature = positive_finite(temperature, "temperature")

    def columns(self, x: FloatArray) -> FloatArray:
        """Softmax of validated actions of shape ``(n, *batch)``."""
        return _softmax_columns(x, self.temperature)

    def fast(self, action: Any, n: int) -> list[float] | None:
        """Softmax of a float ndarray of shape ``(n,)`` with a finite sum."""
        if (
            type(action) is not np.ndarray
            or action.dtype not in _FAST_DTYPES
            or action.shape != (n,)
        ):
            return None
        values: list[float] = action.tolist()
        peak = -_INF  # max(values), found in the pass that refuses NaN and infinities
        for value in values:
            if not -_INF < value < _INF:
                return None
            if value > peak:
                peak = value
        scale = self.temperature
        shifted = []
        for value in values:
            shifted.append((value - peak) / scale)
        # NumPy's exp, as in the kernel: math.exp may round differently.
        weights: list[float] = np.exp(shifted).tolist()
        total = 0.0
        for weight in weights:  # left to right, as _ordered_sum
            total += weight
        probs = []
        for weight in weights:
            probs.append(weight / total)
        return probs

    def binary(self, x: FloatArray) -> FloatArray:
        """``[0, x]`` along a new last axis: ``x`` is the logit of a 1 (a sigmoid after softmax).

        Example:
            >>> TemperedSoftmax().binary(np.array([2.0]))
            array([[0., 2.]])
        """
        return np.stack([np.zeros_like(x), x], axis=-1)
