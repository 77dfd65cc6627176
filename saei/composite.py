"""Composite action spaces behind one flat surrogate ``Box``.

Any nesting of ``Discrete``, ``MultiDiscrete``, ``MultiBinary`` and ``Box`` in
``Tuple`` and ``Dict`` spaces maps to one flat float32 ``Box``, laid out in
Gymnasium's flattening order (:func:`gymnasium.spaces.flatten_space`: ``Tuple``
in order, ``Dict`` in the space's own key order, which Gymnasium sorts for a
plain ``dict``). Each leaf owns one slice of the flat action:

* ``Discrete(n)``: a block of ``n`` entries, mapped to the simplex (or a
  softmax of logits) and sampled;
* ``MultiDiscrete(nvec)``: one such block per component, ``sum(nvec)`` entries;
* ``MultiBinary(shape)``: one entry per bit, the probability of a 1 (the logit
  of a 1 for the logit wrappers), each bit sampled independently;
* ``Box``: its flattened values with its own bounds, clipped to them and to
  its dtype's finite range, cast to its dtype (rounded first for an integer
  dtype) and passed to the task. A finite surrogate value never reaches the
  task as ``inf`` or with its sign flipped by the cast: an ``int64`` leaf given
  ``1e30`` gets its largest value, an unbounded ``float32`` leaf float32's
  largest finite value. The surrogate ``Box`` is float32, so finite leaf bounds
  beyond float32's range (a float64 leaf bounded by ``1e300``) appear there as
  float32's largest finite value; infinite bounds stay infinite.

:class:`CompositeLayout` records which slice is which leaf and maps a flat
surrogate action to the nested structure and back; :class:`CompositeSampler`
is the sampling step ``phi`` for such a space, and :func:`surrogate_sampler`
gives every surrogate wrapper the sampler of its task space (this module builds
on :mod:`saei.sampling`, never the reverse). It samples every discrete leaf
with one :class:`saei.sampling.ActionSampler` over all their categorical blocks
(a ``MultiBinary`` bit is a block of two), so validation, normalisation, masks
and the random stream are those of the plain wrappers.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from saei.sampling import ActionSampler, Sampling, Seed, allowed_actions
from saei.simplex import FloatArray, ProbabilityMap, validated
from saei.spaces import ActionLayout

__all__ = [
    "CompositeLayout",
    "CompositeSampler",
    "Leaf",
    "LeafSpace",
    "Path",
    "surrogate_sampler",
    "task_layout",
]

#: Where a leaf sits in its space: ``Tuple`` indices and ``Dict`` keys, from the root.
Path = tuple[int | str, ...]
LeafSpace = spaces.Discrete | spaces.MultiDiscrete | spaces.MultiBinary | spaces.Box
_LEAVES = (spaces.Discrete, spaces.MultiDiscrete, spaces.MultiBinary, spaces.Box)
_ACCEPTED = (
    "a MultiBinary, or a Tuple/Dict nesting of Discrete, MultiDiscrete, MultiBinary and Box "
    "leaves with at least one discrete leaf, works too"
)


@dataclass(frozen=True)
class Leaf:
    """One leaf of a composite action space and its slice of the flat surrogate action.

    Args:
        path: ``Tuple`` indices and ``Dict`` keys leading to the leaf (``()``: the root).
        space: the leaf's space.
        start: index of its first entry in the flat surrogate action.
        stop: one past its last entry.

    Example:
        >>> task = spaces.Tuple([spaces.Discrete(3), spaces.Box(-1, 1)])
        >>> CompositeLayout.from_space(task).leaves[1]
        Leaf(path=(1,), space=Box(-1.0, 1.0, (1,), float32), start=3, stop=4)

    Change logs:
     * v0.1.0 - Initially added
    """

    path: Path
    space: LeafSpace
    start: int
    stop: int

    @property
    def slice(self) -> slice:
        """The leaf's entries of the flat surrogate action."""
        return slice(self.start, self.stop)

    @property
    def is_discrete(self) -> bool:
        """Whether the wrapper samples this leaf (every leaf but a ``Box``)."""
        return not isinstance(self.space, spaces.Box)


def _walk(space: Any, path: Path) -> Iterator[tuple[Path, LeafSpace]]:
    """The leaves of ``space`` in Gymnasium's flattening order, or ``TypeError``."""
    if isinstance(space, spaces.Tuple):
        for index, subspace in enumerate(space.spaces):
            yield from _walk(subspace, (*path, index))
    elif isinstance(space, spaces.Dict):
        for key, subspace in space.spaces.items():
            yield from _walk(subspace, (*path, key))
    elif isinstance(space, _LEAVES):
        yield path, space
    else:
        raise TypeError(
            "surrogate wrappers take Discrete, MultiDiscrete, MultiBinary and Box leaves "
            f"in Tuple/Dict nestings, received {space!r} at path {path}"
        )


def task_layout(space: Any) -> ActionLayout | CompositeLayout:
    """The layout of a task action space: ``Discrete``/``MultiDiscrete`` or composite.

    An :class:`saei.spaces.ActionLayout` for ``Discrete`` and ``MultiDiscrete``
    (what the plain wrappers use), a :class:`CompositeLayout` for any other
    space; ``TypeError`` for a space with no discrete leaf.

    Example:
        >>> type(task_layout(spaces.MultiDiscrete([2, 3]))).__name__
        'ActionLayout'
        >>> task_layout(spaces.Tuple([spaces.Discrete(2), spaces.Box(0, 1)])).size
        3
    """
    if isinstance(space, spaces.Discrete | spaces.MultiDiscrete):
        return ActionLayout.from_space(space)
    return CompositeLayout.from_space(space)


def _assemble(space: Any, values: Iterator[Any]) -> Any:
    """``values`` (one per leaf, in order) nested as ``space`` nests its leaves."""
    if isinstance(space, spaces.Tuple):
        return tuple(_assemble(subspace, values) for subspace in space.spaces)
    if isinstance(space, spaces.Dict):
        return {key: _assemble(subspace, values) for key, subspace in space.spaces.items()}
    return next(values)


@dataclass(frozen=True)
class CompositeLayout:
    """Which slice of the flat surrogate action is which leaf of a task action space.

    ``leaves`` lists the leaves in Gymnasium's flattening order, each with its
    :class:`Leaf` slice; the flat surrogate action is their concatenation. The
    structured view (:meth:`structured_space`) nests one ``Box`` per leaf as the
    task space nests its leaves; :meth:`unflatten` and :meth:`flatten` convert
    between the two with Gymnasium's own ``unflatten`` and ``flatten``.

    Args:
        space: the task's action space.
        leaves: its leaves and their slices (build both with :meth:`from_space`).

    Example:
        >>> task = spaces.Dict({"move": spaces.Discrete(3), "aim": spaces.Box(-2, 2, (2,))})
        >>> layout = CompositeLayout.from_space(task)
        >>> [(leaf.path, leaf.start, leaf.stop) for leaf in layout.leaves]  # keys sorted
        [(('aim',), 0, 2), (('move',), 2, 5)]
        >>> layout.surrogate_space()
        Box([-2. -2.  0.  0.  0.], [2. 2. 1. 1. 1.], (5,), float32)
        >>> layout.unflatten(np.array([0.5, -1.0, 0.2, 0.3, 0.5]))
        {'aim': array([ 0.5, -1. ], dtype=float32), 'move': array([0.2, 0.3, 0.5], dtype=float32)}
        >>> layout.one_hot({"aim": np.array([1.0, 0.0], np.float32), "move": 2})
        array([1., 0., 0., 0., 1.])

    Change logs:
     * v0.1.0 - Initially added
    """

    space: spaces.Space[Any]
    leaves: tuple[Leaf, ...]

    @classmethod
    def from_space(cls, space: Any) -> CompositeLayout:
        """Reads the layout of ``space``; ``TypeError`` for a space without a discrete leaf.

        Example:
            >>> CompositeLayout.from_space(spaces.Box(0, 1))
            Traceback (most recent call last):
            ...
            TypeError: surrogate wrappers need a Discrete or MultiDiscrete action space, ...
        """
        leaves: list[Leaf] = []
        for path, leaf in _walk(space, ()):
            start = leaves[-1].stop if leaves else 0
            leaves.append(Leaf(path, leaf, start, start + spaces.flatdim(leaf)))
        if not any(leaf.is_discrete for leaf in leaves):
            raise TypeError(
                "surrogate wrappers need a Discrete or MultiDiscrete action space, "
                f"received {space!r} ({_ACCEPTED})"
            )
        return cls(space, tuple(leaves))

    @property
    def size(self) -> int:
        """Length of the flat surrogate action."""
        return self.leaves[-1].stop

    @property
    def discrete_entries(self) -> NDArray[np.bool_]:
        """A boolean vector over the flat action: ``True`` on entries of discrete leaves."""
        entries = np.zeros(self.size, dtype=np.bool_)
        for leaf in self.leaves:
            entries[leaf.slice] = leaf.is_discrete
        return entries

    def leaf(self, *path: int | str) -> Leaf:
        """The leaf at ``path`` (``Tuple`` indices, ``Dict`` keys), or ``KeyError``.

        Example:
            >>> task = spaces.Tuple([spaces.Discrete(2), spaces.MultiBinary(3)])
            >>> CompositeLayout.from_space(task).leaf(1).slice
            slice(2, 5, None)
        """
        for leaf in self.leaves:
            if leaf.path == path:
                return leaf
        raise KeyError(f"no leaf at path {path}; the leaves are at {[x.path for x in self.leaves]}")

    def structured_space(self, low: float = 0.0, high: float = 1.0) -> spaces.Space[Any]:
        """The surrogate action nested like the task space: one float32 ``Box`` per leaf.

        A discrete leaf becomes ``Box(low, high, (entries,))`` (a ``MultiBinary``
        keeps its shape), a ``Box`` leaf keeps its shape and bounds (finite
        bounds beyond float32's range become float32's largest finite value).

        Args:
            low: lower bound of the entries of discrete leaves.
            high: upper bound of the entries of discrete leaves.
        """
        boxes = iter([self._leaf_box(leaf.space, low, high) for leaf in self.leaves])
        return _structure(self.space, boxes)

    def surrogate_space(self, low: float = 0.0, high: float = 1.0) -> spaces.Box:
        """The agent's flat action space: ``flatten_space`` of :meth:`structured_space`."""
        flat = spaces.flatten_space(self.structured_space(low, high))
        assert isinstance(flat, spaces.Box)
        return flat

    def unflatten(self, action: Any) -> Any:
        """A flat surrogate action as the nested structure of :meth:`structured_space`.

        Raises:
            ValueError: ``action`` is not a finite numeric vector of length :attr:`size`.
        """
        flat = validated(action, (self.size,))
        return spaces.unflatten(self.structured_space(), flat)

    def flatten(self, structured: Any) -> NDArray[np.float32]:
        """The inverse of :meth:`unflatten`: a nested surrogate action as one float32 vector."""
        flat = spaces.flatten(self.structured_space(), structured)
        return np.asarray(flat, dtype=np.float32)

    def one_hot(self, task_action: Any) -> FloatArray:
        """The flat surrogate (probability) action that chooses ``task_action`` for sure.

        One-hot blocks for ``Discrete``/``MultiDiscrete`` leaves, the bits of a
        ``MultiBinary`` leaf and the values of a ``Box`` leaf: Gymnasium's
        ``flatten(space, task_action)``.

        Raises:
            ValueError: ``task_action`` is not an element of the task space.
        """
        if not self.space.contains(task_action):
            raise ValueError(f"task action {task_action!r} is not an action of {self.space}")
        return np.asarray(spaces.flatten(self.space, task_action), dtype=np.float64)

    @staticmethod
    def _leaf_box(space: LeafSpace, low: float, high: float) -> spaces.Box:
        if isinstance(space, spaces.Box):
            bounds = _float32_bounds(space.low), _float32_bounds(space.high)
            return spaces.Box(*bounds, space.shape, np.float32)
        shape = space.shape if isinstance(space, spaces.MultiBinary) else (spaces.flatdim(space),)
        return spaces.Box(low, high, shape, np.float32)


def _float32_bounds(bounds: NDArray[Any]) -> NDArray[np.float32]:
    """Box bounds as float32; finite ones beyond its range become its largest finite value."""
    wide = bounds.astype(np.float64)
    limit = float(np.finfo(np.float32).max)
    narrow: NDArray[np.float32] = np.where(
        np.isinf(wide), wide, np.clip(wide, -limit, limit)
    ).astype(np.float32)
    return narrow


class _BoxValues:
    """Flat surrogate values ``(..., entries)`` as values of one ``Box`` leaf.

    Clipped to the leaf's bounds and to its dtype's finite range, rounded for
    an integer dtype, and cast: no finite value becomes ``inf`` (float32 makes
    1e300 ``inf``) or wraps in an integer cast (``int64`` makes 1e30 its
    minimum).
    """

    def __init__(self, space: spaces.Box) -> None:
        self.space = space
        self._integer = bool(np.issubdtype(space.dtype, np.integer))
        if self._integer:
            ints = np.iinfo(space.dtype.name)
            # The largest float64 the cast keeps: float(2**63 - 1) is 2**63, out of range.
            top = float(ints.max)
            self._top = float(np.nextafter(top, 0.0)) if top > ints.max else top
            self._bottom = float(ints.min)  # 0 or -2**k: exact
            self._low, self._high = space.low.ravel(), space.high.ravel()
        else:
            finite = float(np.finfo(space.dtype.name).max)
            self._low = np.maximum(space.low.astype(np.float64).ravel(), -finite)
            self._high = np.minimum(space.high.astype(np.float64).ravel(), finite)

    def __call__(self, x: FloatArray) -> NDArray[Any]:
        if not self._integer:
            return np.clip(x, self._low, self._high).astype(self.space.dtype)
        rounded = np.rint(x)
        cast = np.clip(rounded, self._bottom, self._top).astype(self.space.dtype)
        cast = np.where(rounded > self._top, self._high, cast)  # beyond the float64 reach
        # Clipped in the dtype, exactly: a bound that float64 rounds up (2**60 - 1) holds.
        return np.clip(cast, self._low, self._high)


def _structure(space: Any, boxes: Iterator[spaces.Box]) -> spaces.Space[Any]:
    """``space`` with its leaves replaced by ``boxes``, keeping the key order of ``Dict``s."""
    if isinstance(space, spaces.Tuple):
        return spaces.Tuple([_structure(subspace, boxes) for subspace in space.spaces])
    if isinstance(space, spaces.Dict):
        return spaces.Dict([(key, _structure(sub, boxes)) for key, sub in space.spaces.items()])
    return next(boxes)


def _nested_values(mask: Any) -> NDArray[Any]:
    """A mask given as an array or (nested) sequences of arrays, as one flat array."""
    if isinstance(mask, tuple | list):
        parts = [_nested_values(part) for part in mask]
        return np.concatenate(parts) if parts else np.zeros(0)
    return np.ravel(np.asarray(mask))


class CompositeSampler:
    """phi for a composite action space: samples every discrete leaf, passes ``Box`` leaves.

    The entries of the discrete leaves are gathered into one categorical
    vector (a ``MultiBinary`` bit ``x`` becomes the block
    ``probability_map.binary(x)``) and drawn by one
    :class:`saei.sampling.ActionSampler`; ``Box`` entries are clipped to their
    leaf's bounds and to its dtype's finite range (never ``inf``, never a sign
    flipped by an integer cast), then cast to its dtype. The task action and
    the probabilities come back nested as the task space: a ``Discrete`` leaf's
    probabilities are its ``n``-vector, a ``MultiDiscrete`` leaf's its
    concatenated blocks, a ``MultiBinary`` leaf's the probability of a 1 for
    each bit (in its shape), a ``Box`` leaf's ``None``.

    Action masks (``mask`` of :meth:`draw`) take the structure of Gymnasium's
    ``space.sample(mask=...)``: a tuple for a ``Tuple``, a dict for a ``Dict``
    (missing keys and ``None`` mean no mask), an ``int8`` array per
    ``Discrete`` leaf (0 or 1 in every entry, 1: allowed, at least one 1), for
    ``MultiDiscrete`` one array over all its actions or a tuple of one per
    component (at least one 1 per component), and for ``MultiBinary`` an array
    of its shape with 0 (the bit must be 0), 1 (must be 1) or 2 (free).
    ``Box`` leaves take no mask. Any other mask raises ``ValueError`` naming
    the leaf and the mask.

    Args:
        layout: the task space's :class:`CompositeLayout`.
        probability_map: a :class:`saei.simplex.ProbabilityMap`.
        sampling: ``"sample"`` or ``"greedy"``.
        seed: the generator's first seed (see :meth:`reseed`).

    Example:
        >>> from saei.simplex import SimplexNormalization
        >>> task = spaces.Tuple([spaces.Discrete(2), spaces.MultiBinary(2), spaces.Box(0, 1)])
        >>> layout = CompositeLayout.from_space(task)
        >>> sampler = CompositeSampler(layout, SimplexNormalization(), "greedy")
        >>> action, probs = sampler.draw(np.array([1.0, 3.0, 0.9, 0.2, 1.7]))
        >>> action
        (1, array([1, 0], dtype=int8), array([1.], dtype=float32))
        >>> probs
        (array([0.25, 0.75]), array([0.9, 0.2]), None)
        >>> mask = (np.array([1, 0]), np.array([2, 1]), None)  # action 0; the second bit is 1
        >>> sampler.draw(np.array([1.0, 3.0, 0.9, 0.2, 0.5]), mask)[0][:2]
        (0, array([1, 1], dtype=int8))

    Change logs:
     * v0.1.0 - Initially added
    """

    def __init__(
        self,
        layout: CompositeLayout,
        probability_map: ProbabilityMap,
        sampling: Sampling = "sample",
        seed: Seed = None,
    ) -> None:
        self.layout = layout
        self.probability_map = probability_map
        self._discrete = tuple(leaf for leaf in layout.leaves if leaf.is_discrete)
        self._leaf_layouts: dict[Path, ActionLayout] = {}
        sizes: list[int] = []
        self._blocks: dict[Path, tuple[int, int]] = {}
        self._entries: dict[Path, tuple[int, int]] = {}
        for leaf in self._discrete:
            if isinstance(leaf.space, spaces.MultiBinary):
                leaf_sizes = [2] * (leaf.stop - leaf.start)
            else:
                self._leaf_layouts[leaf.path] = ActionLayout.from_space(leaf.space)
                leaf_sizes = list(self._leaf_layouts[leaf.path].sizes)
            self._blocks[leaf.path] = (len(sizes), len(sizes) + len(leaf_sizes))
            self._entries[leaf.path] = (sum(sizes), sum(sizes) + sum(leaf_sizes))
            sizes += leaf_sizes
        self._box_values = {
            leaf.path: _BoxValues(leaf.space)
            for leaf in layout.leaves
            if isinstance(leaf.space, spaces.Box)
        }
        self.categorical = ActionSampler(
            ActionLayout.from_space(spaces.MultiDiscrete(sizes)), probability_map, sampling, seed
        )
        self.sampling: Sampling = sampling

    def reseed(self, seed: Seed) -> None:
        """Restarts the sampling stream from ``seed``."""
        self.categorical.reseed(seed)

    def draw(self, action: Any, mask: Any = None) -> tuple[Any, Any]:
        """Samples the task action for one flat surrogate action.

        Args:
            action: a finite vector of length ``layout.size``.
            mask: optional action mask, structured as described above.

        Returns:
            ``(task_action, probs)``, both nested as the task space.

        Raises:
            ValueError: ``action`` is not a finite numeric vector of the right
                length, or ``mask`` does not fit the task space.
        """
        x = validated(action, (self.layout.size,)).astype(np.float64)
        allowed = None if mask is None else self.allowed(mask)
        indices, probs = self.categorical.draw(self._categorical(x), allowed)
        return self._task_action(x, np.reshape(indices, -1)), self._probabilities(probs)

    def draw_batch(
        self, actions: Any, masks: NDArray[np.bool_] | None = None, batch: int | None = None
    ) -> tuple[Any, Any]:
        """Samples task actions for a batch of flat surrogate actions.

        Args:
            actions: finite values of shape ``(batch, layout.size)``.
            masks: optional allowed entries, one row of :meth:`allowed` per action.
            batch: the batch size required (default: whatever ``actions`` has).

        Returns:
            ``(task_actions, probs)`` in Gymnasium's batched form of the task
            space (a tuple or dict of arrays with leading dimension ``batch``).
        """
        if batch is None:
            batch = int(np.shape(actions)[0]) if np.ndim(actions) >= 1 else -1
        x = validated(actions, (batch, self.layout.size)).astype(np.float64)
        indices, probs = self.categorical.draw_batch(self._categorical(x), masks, batch)
        return self._task_action(x, indices), self._probabilities(probs)

    def probabilities(self, action: Any) -> Any:
        """The probabilities of every discrete leaf for ``action``, nested as the task space."""
        x = validated(action, (self.layout.size,)).astype(np.float64)
        return self._probabilities(self.categorical.columns(self._categorical(x)))

    def allowed(self, mask: Any) -> NDArray[np.bool_]:
        """One env's action mask as the allowed entries of the categorical vector.

        Raises:
            ValueError: ``mask`` does not have the structure of the task space.
        """
        by_leaf: dict[Path, Any] = {}
        _leaf_masks(self.layout.space, mask, (), by_leaf)
        return np.concatenate(
            [self._leaf_allowed(leaf, by_leaf.get(leaf.path)) for leaf in self._discrete]
        )

    def vector_masks(self, masks: Any, reported: Any) -> NDArray[np.bool_]:
        """Allowed entries per sub-env from ``infos["action_mask"]`` of a vector env.

        Args:
            masks: the vector info value: Gymnasium stacks arrays, nests dicts
                (with ``"_key"`` flags) and keeps tuples in an object array.
            reported: which sub-envs' masks to read (``infos["_action_mask"]``).

        Raises:
            ValueError: a sub-env's mask is refused by :meth:`allowed`; the
                message starts with its row (sub-env index).
        """
        rows = []
        for row, read in enumerate(reported):
            try:
                rows.append(self.allowed(_sub_env(masks, row) if read else None))
            except ValueError as error:
                raise ValueError(f"row {row}: {error}") from None
        return np.stack(rows)

    def _categorical(self, x: FloatArray) -> FloatArray:
        """The inputs of the categorical sampler, ``(..., entries)``, from flat actions."""
        parts = []
        for leaf in self._discrete:
            block = x[..., leaf.slice]
            if isinstance(leaf.space, spaces.MultiBinary):
                block = self.probability_map.binary(block).reshape(block.shape[:-1] + (-1,))
            parts.append(block)
        return np.concatenate(parts, axis=-1)

    def _task_action(self, x: FloatArray, indices: NDArray[np.int64]) -> Any:
        batch = indices.shape[:-1]
        values = []
        for leaf in self.layout.leaves:
            space = leaf.space
            if isinstance(space, spaces.Box):
                value = self._box_values[leaf.path](x[..., leaf.slice])
                values.append(value.reshape(batch + space.shape))
                continue
            lo, hi = self._blocks[leaf.path]
            if isinstance(space, spaces.MultiBinary):
                values.append(indices[..., lo:hi].reshape(batch + space.shape).astype(space.dtype))
            else:
                values.append(self._leaf_layouts[leaf.path].to_task_action(indices[..., lo:hi]))
        return _assemble(self.layout.space, iter(values))

    def _probabilities(self, probs: FloatArray) -> Any:
        batch = probs.shape[:-1]
        values: list[FloatArray | None] = []
        for leaf in self.layout.leaves:
            if not leaf.is_discrete:
                values.append(None)
                continue
            lo, hi = self._entries[leaf.path]
            leaf_probs = probs[..., lo:hi]
            if isinstance(leaf.space, spaces.MultiBinary):
                pairs = leaf_probs.reshape(batch + (-1, 2))
                leaf_probs = pairs[..., 1].reshape(batch + leaf.space.shape)
            values.append(leaf_probs)
        return _assemble(self.layout.space, iter(values))

    def _leaf_allowed(self, leaf: Leaf, mask: Any) -> NDArray[np.bool_]:
        lo, hi = self._entries[leaf.path]
        if mask is None:
            return np.ones(hi - lo, dtype=np.bool_)
        values = _nested_values(mask)
        if isinstance(leaf.space, spaces.MultiBinary):
            if values.shape != (leaf.stop - leaf.start,) or not np.isin(values, (0, 1, 2)).all():
                raise ValueError(
                    f"action mask of the MultiBinary leaf at path {leaf.path} must hold 0 (bit "
                    f"is 0), 1 (bit is 1) or 2 (free) in shape {leaf.space.shape}, "
                    f"received {mask!r}"
                )
            return np.stack([values != 1, values != 0], axis=-1).reshape(-1)
        name = f"action mask of the {leaf.space} leaf at path {leaf.path}"
        if values.shape != (hi - lo,):
            raise ValueError(
                f"{name} must have {hi - lo} entries (one per action), received {mask!r}"
            )
        return allowed_actions(values, mask, self._leaf_layouts[leaf.path].offsets, name)


def surrogate_sampler(
    space: Any, probability_map: ProbabilityMap, sampling: Sampling, respect_action_mask: bool
) -> ActionSampler | CompositeSampler:
    """The sampler of a surrogate wrapper around a task action ``space``.

    Validates what every surrogate wrapper (single or vector) is given: the
    space (``TypeError`` unless ``Discrete``/``MultiDiscrete`` or a composite
    space), ``sampling`` and ``respect_action_mask``. ``Discrete`` and
    ``MultiDiscrete`` get an :class:`saei.sampling.ActionSampler`, any other
    space a :class:`CompositeSampler`.

    Example:
        >>> from saei.simplex import SimplexNormalization
        >>> type(surrogate_sampler(spaces.Discrete(3), SimplexNormalization(), "sample", True))
        <class 'saei.sampling.ActionSampler'>
        >>> surrogate_sampler(spaces.Box(0, 1), SimplexNormalization(), "sample", True)
        Traceback (most recent call last):
        ...
        TypeError: surrogate wrappers need a Discrete or MultiDiscrete action space, received Box...
    """
    layout = task_layout(space)
    if not isinstance(respect_action_mask, bool):
        raise TypeError(f"respect_action_mask must be a bool, received {respect_action_mask!r}")
    if isinstance(layout, ActionLayout):
        return ActionSampler(layout, probability_map, sampling)
    return CompositeSampler(layout, probability_map, sampling)


def _leaf_masks(space: Any, mask: Any, path: Path, out: dict[Path, Any]) -> None:
    """Collects the mask of each leaf under ``space`` into ``out``; ``ValueError`` on a misfit."""
    if mask is None:
        return
    if isinstance(space, spaces.Tuple):
        if not isinstance(mask, tuple | list) or len(mask) != len(space.spaces):
            raise ValueError(
                f"action mask at path {path} must be a tuple of {len(space.spaces)} masks "
                f"(None for no mask) for {space}, received {mask!r}"
            )
        for index, (subspace, submask) in enumerate(zip(space.spaces, mask, strict=True)):
            _leaf_masks(subspace, submask, (*path, index), out)
    elif isinstance(space, spaces.Dict):
        unknown = set(mask) - set(space.spaces) if isinstance(mask, Mapping) else None
        if unknown is None or unknown:
            raise ValueError(
                f"action mask at path {path} must be a dict with keys among "
                f"{list(space.spaces)} for {space}, received {mask!r}"
            )
        for key, submask in mask.items():
            _leaf_masks(space.spaces[key], submask, (*path, key), out)
    elif isinstance(space, spaces.Box):
        raise ValueError(f"the Box leaf at path {path} takes no action mask, received {mask!r}")
    else:
        out[path] = mask


def _sub_env(masks: Any, index: int) -> Any:
    """Sub-env ``index``'s entry of a vector info value (nested dicts with ``_key`` flags)."""
    if not isinstance(masks, Mapping):
        return masks[index]
    entry = {}
    for key, value in masks.items():
        flags = masks.get(f"_{key}")  # which sub-envs reported this key
        if not key.startswith("_") and (flags is None or flags[index]):
            entry[key] = _sub_env(value, index)
    return entry
