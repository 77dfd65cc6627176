"""The surrogate of a factored task: one simplex per component of a ``MultiDiscrete`` action.

:class:`FactoredSurrogateMDP` is the theory of the surrogate wrappers on a
``MultiDiscrete`` (or ``Tuple`` of ``Discrete``) task: the components are
sampled independently, so the surrogate's action set is a product of
simplices, a strict subset of the joint simplex, yet its optimum is the task's.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike

from saei.mdp._chain import Solution, action_values
from saei.mdp._checks import (
    IMPROVEMENT_RTOL,
    FloatArray,
    as_real_array,
    check_iterations,
    check_shape,
    check_simplex_rows,
    check_state,
    one_hot,
    uniform,
)
from saei.mdp.tabular import TabularMDP

__all__ = ["FactoredSurrogateMDP"]


def _component_sizes(components: Any) -> tuple[int, ...]:
    """The component sizes of ``nvec``, a ``MultiDiscrete`` or a ``Tuple`` of ``Discrete``."""
    if isinstance(components, gym.spaces.MultiDiscrete):
        return tuple(int(n) for n in components.nvec.ravel())
    parts = components.spaces if isinstance(components, gym.spaces.Tuple) else None
    if parts is not None and all(isinstance(s, gym.spaces.Discrete) for s in parts):
        return tuple(int(s.n) for s in parts if isinstance(s, gym.spaces.Discrete))
    if isinstance(components, gym.spaces.Space):
        raise TypeError(
            "a factored action space is a MultiDiscrete or a Tuple of Discrete, "
            f"received {components}"
        )
    sizes = np.asarray(components)
    if sizes.dtype.kind not in "iu" or sizes.ndim != 1 or sizes.size == 0:
        raise TypeError(f"components must be a 1-D sequence of ints, received {components!r}")
    if (sizes < 1).any():
        raise ValueError(f"every component needs >= 1 action, received {components!r}")
    return tuple(int(n) for n in sizes)


class FactoredSurrogateMDP:
    """The surrogate of a factored task: a ``MultiDiscrete`` or ``Tuple`` of ``Discrete`` space.

    Such a task is a :class:`TabularMDP` over the product of its components:
    joint action ``(a_1, ..., a_k)`` of a space with sizes ``nvec`` is action
    ``np.ravel_multi_index((a_1, ..., a_k), nvec)`` of ``mdp`` (row-major, the
    last component fastest; a space's ``start`` only relabels). The surrogate
    wrappers give the agent one simplex block per component and sample the
    components independently, so the surrogate action at a state is a point
    of the product of simplices and the task action is drawn from the product
    distribution ``p(a) = prod_i p_i(a_i)``. A surrogate policy ``mu`` is an
    ``(S, sum(nvec))`` matrix whose rows are the wrapper's flat actions: the
    blocks concatenated, each on its simplex.

    Product distributions are a strict subset of the joint simplex, yet the
    surrogate's optimum is the task's: the task has a deterministic optimal
    policy and every vertex of the joint simplex is a product of one-hot
    blocks. Gradient ascent over the product can stop at a stationary point
    that is not optimal (two components that must coordinate), so
    :meth:`optimize` runs policy iteration over the product of simplices:
    ``Q~_mu(s, p)`` is multilinear in the blocks of ``p``, so its maximum over
    the product of simplices sits at a vertex, one action per component.

    Args:
        mdp: the task MDP, with ``prod(nvec)`` actions.
        components: ``nvec`` (a sequence of ints), or the task's
            ``MultiDiscrete`` / ``Tuple`` of ``Discrete`` action space.

    Example:
        >>> # two components that must agree: (0, 0) pays 1, (1, 1) pays 2, a mismatch 0
        >>> mdp = TabularMDP(P=[[[0.0, 1.0]] * 4, [[0.0, 1.0]] * 4],
        ...                  R=[[1.0, 0.0, 0.0, 2.0], [0.0] * 4], gamma=1.0)
        >>> factored = FactoredSurrogateMDP(mdp, [2, 2])
        >>> factored.evaluate([[0.5, 0.5, 0.5, 0.5], [0.5, 0.5, 0.5, 0.5]])[0]
        np.float64(0.75)
        >>> solution = factored.optimize()
        >>> solution.V[0], solution.policy[0]
        (np.float64(2.0), array([0., 1., 0., 1.]))

    Change logs:
     * v0.1.0 - Initially added
    """

    def __init__(self, mdp: TabularMDP, components: Any) -> None:
        if not isinstance(mdp, TabularMDP):
            raise TypeError(f"mdp must be a TabularMDP, received {type(mdp).__name__}")
        self.mdp = mdp
        self.nvec = _component_sizes(components)
        if int(np.prod(self.nvec)) != mdp.n_actions:
            raise ValueError(
                f"components {list(self.nvec)} give {int(np.prod(self.nvec))} joint actions, "
                f"but the MDP has {mdp.n_actions}"
            )
        self.offsets = tuple(int(o) for o in np.cumsum((0, *self.nvec)))
        # joint action -> its index in each component, shape (A, k)
        self._indices = np.stack(np.unravel_index(np.arange(mdp.n_actions), self.nvec), axis=1)

    @property
    def size(self) -> int:
        """Length of one surrogate action: ``sum(nvec)``."""
        return self.offsets[-1]

    def joint(self, mu: ArrayLike) -> FloatArray:
        """Return the task policy ``phi . mu``: row ``s`` is the product distribution of ``mu[s]``.

        Args:
            mu: surrogate policy, ``(S, sum(nvec))``, each block of each row on its simplex.

        Returns:
            The ``(S, A)`` task policy.

        Example:
            >>> mdp = TabularMDP(P=[[[1.0]] * 6], R=[[0.0] * 6], gamma=0.5)
            >>> FactoredSurrogateMDP(mdp, [2, 3]).joint([[0.5, 0.5, 1.0, 0.0, 0.0]])
            array([[0.5, 0. , 0. , 0.5, 0. , 0. ]])
        """
        blocks = self._check_mu(mu)
        joint = np.ones((self.mdp.n_states, self.mdp.n_actions))
        for i, (lo, hi) in enumerate(zip(self.offsets[:-1], self.offsets[1:], strict=True)):
            joint *= blocks[:, lo:hi][:, self._indices[:, i]]
        return joint

    def evaluate(self, mu: ArrayLike) -> FloatArray:
        """Return the exact value of surrogate policy ``mu``, as :meth:`TabularMDP.evaluate`."""
        return self.mdp.evaluate(self.joint(mu))

    def q_value(self, state: int, p: ArrayLike, mu: ArrayLike) -> float:
        """Return ``Q~_mu(state, p)``: surrogate action ``p`` (blocks concatenated), then ``mu``.

        Multilinear in the blocks of ``p``: ``sum_a prod_i p_i(a_i) Q_pi(state, a)``
        for ``pi = phi . mu``.

        Example:
            >>> mdp = TabularMDP(P=[[[1.0]] * 4], R=[[1.0, 0.0, 0.0, 2.0]], gamma=0.5)
            >>> # p draws (0, 1) or (1, 1): reward 0 or 2; then mu's (1, 1) is worth 2 / (1 - 0.5)
            >>> FactoredSurrogateMDP(mdp, [2, 2]).q_value(0, [0.5, 0.5, 0.0, 1.0], [[0, 1, 0, 1]])
            3.0
        """
        s = check_state(state, self.mdp.n_states)
        first = self.joint(
            np.broadcast_to(np.asarray(p, np.float64), (self.mdp.n_states, self.size))
        )
        return float(first[s] @ self.mdp.q_values(self.joint(mu))[s])

    def optimize(self, max_iterations: int = 1_000) -> Solution:
        """Find an optimal surrogate policy by policy iteration over the product of simplices.

        Starts from uniform blocks; evaluates each policy exactly through its
        product distribution; at every state moves to the best vertex of the
        product of simplices (one action per component) only when it beats the
        current value by more than rounding, as :meth:`TabularMDP.policy_iteration`
        does, so proper policies stay proper when ``gamma = 1``.

        Args:
            max_iterations: the most improvement steps before a ``RuntimeError``.

        Returns:
            A :class:`Solution` whose ``policy`` is the surrogate policy
            ``(S, sum(nvec))`` and ``Q`` the task's ``(S, A)`` action values under it.
        """
        check_iterations(max_iterations)
        mu = np.concatenate([uniform(self.mdp.n_states, n) for n in self.nvec], axis=1)
        for iteration in range(1, max_iterations + 1):
            values = self.evaluate(mu)
            q = action_values(self.mdp.P, self.mdp.R, self.mdp.gamma, values)
            improves = q.max(axis=1) > values + IMPROVEMENT_RTOL * (1.0 + np.abs(values))
            if not improves.any():
                return Solution(values, q, mu, iteration)
            best = self._indices[q.argmax(axis=1)]  # (S, k): the best vertex of each state
            vertex = np.concatenate(
                [one_hot(best[:, i], n) for i, n in enumerate(self.nvec)], axis=1
            )
            mu = np.where(improves[:, None], vertex, mu)
        raise RuntimeError(f"policy iteration did not converge in {max_iterations} steps")

    def _check_mu(self, mu: ArrayLike) -> FloatArray:
        blocks = as_real_array(mu, "mu")
        check_shape(blocks, (self.mdp.n_states, self.size), "mu")
        for i, (lo, hi) in enumerate(zip(self.offsets[:-1], self.offsets[1:], strict=True)):
            check_simplex_rows(blocks[:, lo:hi], f"mu block {i}")
        return blocks
