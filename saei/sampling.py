"""The hidden sampling step phi: from probability vectors to discrete actions.

:class:`ActionSampler` is the one object every surrogate wrapper (single and
vector) and :class:`saei.TaskPolicy` use to turn an agent's continuous action
into a task action. It owns its random generator, seeded by the caller, never
the global NumPy state and never the task env's generator.

Sampling is by inversion: with ``u ~ U[0, 1)`` the chosen index is the number
of cumulative probabilities ``<= u``, so an action of zero probability is never
chosen (if rounding leaves ``u`` above the total, the last action with mass is
taken). :func:`index_from_uniform` (pure Python, for one vector or a few on the hot path)
and :func:`indices_from_uniform` (NumPy, batched) implement the same rule and
agree bit for bit.
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from typing import Any, Final, Literal

import numpy as np
from numpy.typing import NDArray

from saei.simplex import FloatArray, ProbabilityMap, mask_columns, mask_values, validated
from saei.spaces import ActionLayout

__all__ = [
    "SAMPLINGS",
    "ActionSampler",
    "Sampling",
    "UniformStream",
    "allowed_actions",
    "index_columns",
    "index_from_uniform",
    "indices_from_uniform",
    "python_seed",
    "sampling_generator",
]

Sampling = Literal["sample", "greedy"]
SAMPLINGS: Final = ("sample", "greedy")
#: Salt mixed into every seed, so the wrapper's stream differs from the stream
#: of an inner env seeded with the same integer.
_SEED_SALT: Final = 0x5AE1
#: Up to this many rows, an unmasked ``Discrete`` batch is sampled row by row
#: in pure Python (``ActionSampler._draw_rows``), where NumPy's per-call cost
#: would dominate; beyond it, in one NumPy pass.
_ROW_BY_ROW_BATCH: Final = 16
Seed = int | Sequence[int] | None


def python_seed(seed: Any) -> Any:
    """``seed`` with NumPy integers made Python ints (Gymnasium accepts only ``int``).

    A sequence (one seed per sub-env) is converted entry by entry; anything
    else is returned unchanged, for the env's own ``reset`` to accept or refuse.

    Example:
        >>> python_seed(np.int64(3)), python_seed([np.int64(1), None])
        (3, [1, None])
    """
    if isinstance(seed, numbers.Integral):
        return int(seed)
    if isinstance(seed, np.ndarray):
        seed = seed.tolist()
    if isinstance(seed, list | tuple):
        return [int(s) if isinstance(s, numbers.Integral) else s for s in seed]
    return seed


def sampling_generator(seed: Seed = None) -> np.random.Generator:
    """A PCG64 generator for sampling, independent of envs seeded with ``seed``.

    Args:
        seed: an int, a sequence of ints (vector envs), or ``None`` for fresh
            OS entropy.

    Returns:
        A new generator; the same ``seed`` always gives the same stream.

    Example:
        >>> float(sampling_generator(0).random()) == float(sampling_generator(0).random())
        True
    """
    seed = python_seed(seed)
    entropy = None if seed is None else (seed if isinstance(seed, int) else list(seed))
    sequence = np.random.SeedSequence(entropy, spawn_key=(_SEED_SALT,))
    return np.random.Generator(np.random.PCG64(sequence))


class UniformStream:
    """Uniform draws in ``[0, 1)`` from a seeded generator, fetched in blocks.

    One call to ``Generator.random`` costs far more than reading a float from a
    list, so draws are made ``block`` at a time. They are handed out in the
    generator's order, so the stream is the one ``generator.random(k)`` gives
    (what the vector wrappers draw), whatever the block size.

    Args:
        seed: passed to :func:`sampling_generator`.
        block: how many uniforms to draw at once.

    Example:
        >>> a, b = UniformStream(seed=3), UniformStream(seed=3)
        >>> [a.next() for _ in range(5)] == [b.next() for _ in range(5)]
        True
    """

    def __init__(self, seed: Seed = None, block: int = 256) -> None:
        self._block = block
        self.reseed(seed)

    def reseed(self, seed: Seed) -> None:
        """Restarts the stream from ``seed`` (``None``: fresh entropy)."""
        self.generator = sampling_generator(seed)
        self._buffer: list[float] = []

    def next(self) -> float:
        """The next uniform of the stream."""
        if not self._buffer:
            # Reversed, so that pop() from the end hands them out in order.
            self._buffer = self.generator.random(self._block)[::-1].tolist()
        return self._buffer.pop()

    def take(self, count: int) -> list[float]:
        """The next ``count`` uniforms of the stream."""
        return [self.next() for _ in range(count)]


def allowed_actions(
    values: NDArray[Any], mask: Any, offsets: Sequence[int], name: str = "action mask"
) -> NDArray[np.bool_]:
    """An action mask's ``values`` (rows of one entry per action) as booleans, or ``ValueError``.

    Every entry must equal 0 or 1 (``bool``, integer or float; 1: allowed),
    Gymnasium's convention: NaN, ``None``, 0.5 or 2 say nothing clear about the
    action. Every component (of every row) must allow at least one action:
    otherwise no legal action is left to send to the task.

    Args:
        values: ``np.asarray`` of the mask, shape ``(..., offsets[-1])``.
        mask: the mask as received, for the message.
        offsets: where each component starts, and where the last ends.
        name: what the mask is, for the message.

    Example:
        >>> allowed_actions(np.array([0, 1, 1], np.int8), None, (0, 3))
        array([False,  True,  True])
        >>> allowed_actions(np.array([1.0, np.nan]), [1.0, float("nan")], (0, 2))
        Traceback (most recent call last):
        ...
        ValueError: action mask must hold 0 or 1 (1: allowed) in every entry, received [1.0, nan]
        >>> allowed_actions(np.array([1, 0, 0, 0]), [1, 0, 0, 0], (0, 2, 4))
        Traceback (most recent call last):
        ...
        ValueError: action mask allows no action in component 1 (it must allow at least one ...
    """
    if values.ndim == 1 and values.dtype.kind in "biuf":
        # One mask, the single-env case: a handful of entries, checked in Python
        # several times faster than by NumPy calls; on a refusal the NumPy path
        # below says why.
        entries = values.tolist()
        if set(entries) <= {0, 1}:
            for lo, hi in zip(offsets[:-1], offsets[1:], strict=True):
                if 1 not in entries[lo:hi]:
                    break
            else:
                return np.asarray(values != 0, dtype=np.bool_)
    if values.dtype == np.bool_:
        allowed: NDArray[np.bool_] = values
    else:
        valid = (values == 0) | (values == 1)  # False for NaN, None, strings
        if not valid.all():
            of_row, shown = _offending_row(values, valid, mask)
            raise ValueError(
                f"{name}{of_row} must hold 0 or 1 (1: allowed) in every entry, received {shown!r}"
            )
        allowed = np.asarray(values != 0, dtype=np.bool_)
    # Each component's entries reduced along a contiguous leading axis: several
    # times faster than ``any(axis=-1)`` over a short last axis.
    columns = np.ascontiguousarray(allowed.T)  # a mask is one row or a batch of rows
    for component, (lo, hi) in enumerate(zip(offsets[:-1], offsets[1:], strict=True)):
        some = np.logical_or.reduce(columns[lo:hi], axis=0)
        if not some.all():
            of_row, shown = _offending_row(values, some, mask)
            raise ValueError(
                f"{name}{of_row} allows no action in component {component} (it must allow at "
                f"least one per component), received {shown!r}"
            )
    return allowed


def _offending_row(values: NDArray[Any], ok: NDArray[np.bool_], mask: Any) -> tuple[str, Any]:
    """For a batch of masks, ``" of row i"`` and the values of the first row not ``ok``.

    ``ok`` has one entry per mask entry, or (reduced over the entries) per row.
    """
    if values.ndim < 2:
        return "", mask
    row = int(np.argwhere(~ok)[0][0])
    return f" of row {row}", values[row]


def index_from_uniform(probs: Sequence[float], u: float) -> int:
    """Inversion sampling of one probability vector (pure Python).

    Args:
        probs: a probability vector.
        u: a uniform draw in ``[0, 1)``.

    Returns:
        The first index whose cumulative probability exceeds ``u``.

    Example:
        >>> index_from_uniform([0.5, 0.0, 0.5], 0.5)
        2
    """
    cumulative = 0.0
    index = 0  # counted by hand: cheaper than enumerate() for a few actions
    for p in probs:
        cumulative += p
        if u < cumulative:
            return index
        index += 1
    return max(i for i, p in enumerate(probs) if p > 0.0)


def index_columns(
    probs: FloatArray, u: FloatArray, workspace: FloatArray | None = None
) -> NDArray[np.int64]:
    """:func:`indices_from_uniform` for probabilities laid out ``(n, *batch)``.

    The cumulative sum runs as a loop over the (few) actions, each step a
    vectorised add over the batch: several times faster than ``np.cumsum``
    along a short axis, and the same additions in the same order. It is built
    in ``workspace`` (a float64 array of ``probs.size`` entries) when given.
    """
    n = probs.shape[0]
    flat = probs.reshape(n, -1)
    if workspace is None:
        cumulative = flat.copy()
    else:
        cumulative = workspace.reshape(flat.shape)
        np.copyto(cumulative, flat)
    for i in range(1, n):
        np.add(cumulative[i - 1], cumulative[i], out=cumulative[i])
    indices = (cumulative <= np.reshape(u, -1)).sum(axis=0)
    overshoot = indices >= n
    if overshoot.any():
        last_with_mass = n - 1 - np.argmax(probs.reshape(n, -1)[::-1] > 0.0, axis=0)
        indices = np.where(overshoot, last_with_mass, indices)
    result: NDArray[np.int64] = indices.reshape(probs.shape[1:]).astype(np.int64, copy=False)
    return result


def indices_from_uniform(probs: FloatArray, u: FloatArray) -> NDArray[np.int64]:
    """Inversion sampling of each row of ``probs`` (NumPy, batched).

    Args:
        probs: probability vectors, shape ``(..., n)``.
        u: uniform draws in ``[0, 1)``, shape ``probs.shape[:-1]``.

    Returns:
        Chosen indices, shape ``probs.shape[:-1]``; the same as
        :func:`index_from_uniform` row by row.

    Example:
        >>> indices_from_uniform(np.array([[0.5, 0.0, 0.5], [1.0, 0.0, 0.0]]), np.array([0.5, 0.9]))
        array([2, 0])
    """
    return index_columns(np.moveaxis(probs, -1, 0), u)


class ActionSampler:
    """phi: a surrogate action in, a task action and the probabilities out.

    Validates the action (:func:`saei.simplex.validated`), maps each block to
    the simplex with ``probability_map``, removes masked mass, then samples
    (or, with ``sampling="greedy"``, takes the first most likely action) block
    by block.

    Args:
        layout: the task's action blocks.
        probability_map: a :class:`saei.simplex.ProbabilityMap`.
        sampling: ``"sample"`` or ``"greedy"``.
        seed: the generator's first seed (see :meth:`reseed`).

    Example:
        >>> from gymnasium.spaces import Discrete
        >>> from saei.simplex import SimplexNormalization
        >>> layout = ActionLayout.from_space(Discrete(3))
        >>> sampler = ActionSampler(layout, SimplexNormalization(), "greedy")
        >>> sampler.draw(np.array([1.0, 3.0, 0.0]))
        (1, array([0.25, 0.75, 0.  ]))
        >>> sampler.draw_batch(np.array([[1.0, 3.0, 0.0], [0.0, 0.0, 2.0]]))[0]
        array([1, 2])
    """

    def __init__(
        self,
        layout: ActionLayout,
        probability_map: ProbabilityMap,
        sampling: Sampling = "sample",
        seed: Seed = None,
    ) -> None:
        if sampling not in SAMPLINGS:
            raise ValueError(f"sampling must be one of {SAMPLINGS}, received {sampling!r}")
        self.layout = layout
        self.probability_map = probability_map
        self.sampling: Sampling = sampling
        self.uniforms = UniformStream(seed)
        self._n = layout.size
        self._blocks = tuple(zip(layout.offsets[:-1], layout.offsets[1:], strict=True))
        self._single = len(self._blocks) == 1 and layout.is_discrete
        self._start = layout.starts[0]
        self._fast = probability_map.fast
        self._greedy = sampling == "greedy"
        self._workspaces: dict[str, FloatArray] = {}

    def reseed(self, seed: Seed) -> None:
        """Restarts the sampling stream from ``seed``."""
        self.uniforms.reseed(seed)

    def draw(self, action: Any, mask: Any = None) -> tuple[Any, FloatArray]:
        """Samples the task action for one surrogate action.

        Args:
            action: a finite vector of length ``layout.size``.
            mask: optional allowed-action mask (see :meth:`as_flat_mask`).

        Returns:
            ``(task_action, probs)``: the action for the task env and the
            float64 probability vector it was drawn from.
        """
        if self._single:
            probs = self._fast(action, self._n)
            if probs is not None:
                if mask is not None:
                    probs = mask_values(probs, self.as_flat_mask(mask, (self._n,)).tolist())
                if self._greedy:
                    return self._start + probs.index(max(probs)), np.array(probs)
                index = index_from_uniform(probs, self.uniforms.next())
                return self._start + index, np.array(probs)
        x = validated(action, (self._n,)).astype(np.float64)
        columns = self.columns(x, None if mask is None else self.as_flat_mask(mask, (self._n,)))
        u = None if self._greedy else np.array(self.uniforms.take(len(self._blocks)))
        return self.layout.to_task_action(self._choose(columns, u)), columns

    def draw_batch(
        self, actions: Any, masks: Any = None, batch: int | None = None
    ) -> tuple[Any, FloatArray]:
        """Samples task actions for a batch of surrogate actions.

        Args:
            actions: finite values of shape ``(batch, layout.size)``.
            masks: optional masks of shape ``(batch, layout.size)``.
            batch: the batch size required (default: whatever ``actions`` has).

        Returns:
            ``(task_actions, probs)`` with leading dimension ``batch``.
        """
        if batch is None:
            batch = int(np.shape(actions)[0]) if np.ndim(actions) >= 1 else -1
        if masks is None and self._single and 0 < batch <= _ROW_BY_ROW_BATCH:
            drawn = self._draw_rows(actions, batch)
            if drawn is not None:
                return drawn
        rows = validated(actions, (batch, self._n))
        x = self._workspace("actions", (self._n, batch))
        np.copyto(x, rows.T)
        allowed = None if masks is None else self.as_flat_mask(masks, (batch, self._n)).T
        columns = self.columns(x, allowed)
        u = None if self._greedy else self.uniforms.generator.random((len(self._blocks), batch))
        return self.layout.to_task_action(self._choose(columns, u)), columns.T

    def _draw_rows(self, actions: Any, batch: int) -> tuple[NDArray[np.int64], FloatArray] | None:
        """:meth:`draw_batch` of a small unmasked batch, row by row on the single-env fast path.

        About thirty NumPy calls sample a batch whatever its size: for a few
        rows, the pure-Python path of :meth:`draw` is several times cheaper,
        and it gives the same bits and draws the same uniforms. ``None``
        (nothing drawn) unless every row takes that path.
        """
        if type(actions) is not np.ndarray or actions.shape != (batch, self._n):
            return None
        rows = []
        for row in actions:
            probs = self._fast(row, self._n)
            if probs is None:
                return None
            rows.append(probs)
        if self._greedy:
            indices = [probs.index(max(probs)) for probs in rows]
        else:
            u = self.uniforms.generator.random(batch).tolist()
            indices = [index_from_uniform(probs, v) for probs, v in zip(rows, u, strict=True)]
        return np.array(indices, dtype=np.int64) + self._start, np.array(rows)

    def _workspace(self, name: str, shape: tuple[int, ...]) -> FloatArray:
        """A float64 scratch array kept between calls of the same batch shape.

        NumPy allocates arrays over about 128 KiB with ``mmap``, so fresh large
        temporaries on every step cost page faults; reusing them keeps
        ``draw_batch`` several times faster for big batches.
        """
        buffer = self._workspaces.get(name)
        if buffer is None or buffer.shape != shape:
            buffer = self._workspaces[name] = np.empty(shape, dtype=np.float64)
        return buffer

    def columns(self, x: FloatArray, allowed: NDArray[np.bool_] | None = None) -> FloatArray:
        """Probabilities of validated actions laid out ``(size, *batch)``.

        Args:
            x: finite float64 actions, action axis first.
            allowed: optional boolean mask of the same shape.
        """
        if self._single:
            probs = self.probability_map.columns(x)
        else:
            probs = np.concatenate(
                [self.probability_map.columns(x[lo:hi]) for lo, hi in self._blocks]
            )
        if allowed is not None:
            probs = np.concatenate(
                [mask_columns(probs[lo:hi], allowed[lo:hi]) for lo, hi in self._blocks]
            )
        return probs

    def as_flat_mask(self, mask: Any, shape: tuple[int, ...]) -> NDArray[np.bool_]:
        """A mask as a boolean array of ``shape`` (rows of one entry per action).

        Accepts Gymnasium's forms: one array over all actions, or (for
        ``MultiDiscrete``) a tuple with one array per component.

        Raises:
            ValueError: the mask has another shape, or :func:`allowed_actions`
                refuses it (an entry that is not 0 or 1, a component with no
                allowed action).
        """
        received = mask
        if isinstance(mask, tuple | list) and len(mask) == len(self._blocks) > 1:
            mask = np.concatenate([np.asarray(m) for m in mask], axis=-1)
        values = np.asarray(mask)
        if values.shape != shape:
            raise ValueError(
                f"action mask must have shape {shape} (one entry per action), "
                f"received shape {values.shape}: {received!r}"
            )
        return allowed_actions(values, received, self.layout.offsets)

    def _choose(self, probs: FloatArray, u: FloatArray | None) -> NDArray[np.int64]:
        """Per-block indices, shape ``(*batch, blocks)``, from ``(size, *batch)`` probs."""
        if u is None:
            picks = [np.argmax(probs[lo:hi], axis=0) for lo, hi in self._blocks]
        else:
            workspace = self._workspace("cumulative", probs.shape)
            picks = [
                index_columns(probs[lo:hi], u[b], workspace[lo:hi])
                for b, (lo, hi) in enumerate(self._blocks)
            ]
        # One block: a view with the block axis, not np.stack's copy.
        stacked = picks[0][..., np.newaxis] if len(picks) == 1 else np.stack(picks, axis=-1)
        indices: NDArray[np.int64] = stacked.astype(np.int64, copy=False)
        return indices
