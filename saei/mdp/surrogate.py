"""The probability surrogate of a tabular MDP: its action at a state is a point of the simplex.

:class:`SurrogateMDP` is the surrogate MDP of the SAEI paper, built from a
:class:`~saei.mdp.TabularMDP` (``mdp.surrogate()``). Its own transition and
reward functions are evaluated exactly, and :meth:`SurrogateMDP.optimize`
maximises its return over the simplex itself, never calling the task's
solvers, so the equivalence theorem can be checked to machine precision.
:func:`observation_map` describes aliasing (a partially observed task).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from saei.mdp._chain import (
    BoolArray,
    Solution,
    action_values,
    chain_value,
    policy_chain,
    solve,
    terminates,
)
from saei.mdp._checks import (
    FloatArray,
    IntArray,
    check_iterations,
    check_state,
    check_tol,
    simplex_rows,
    uniform,
)
from saei.simplex import project_onto_simplex

__all__ = ["SurrogateMDP", "TaskMDP", "observation_map"]

# Armijo constant and largest step of the projected-gradient ascent in SurrogateMDP.optimize.
_ARMIJO = 1e-4
_MAX_STEP = 1e12


@runtime_checkable
class TaskMDP(Protocol):
    """What a :class:`SurrogateMDP` reads of its task: a :class:`~saei.mdp.TabularMDP`.

    A protocol rather than the class itself, so that this module does not
    import the one that builds surrogates (``TabularMDP.surrogate``).

    Example:
        >>> from saei.mdp import TabularMDP
        >>> isinstance(TabularMDP([[[1.0]]], [[0.0]], gamma=0.5), TaskMDP), isinstance([], TaskMDP)
        (True, False)
    """

    P: FloatArray
    R: FloatArray
    gamma: float
    terminal: BoolArray

    @property
    def n_states(self) -> int: ...

    @property
    def n_actions(self) -> int: ...

    def _check_well_posed(self) -> None: ...


def observation_map(observations: ArrayLike | None, n_states: int) -> IntArray:
    """Validate a map from states to observations (the aliasing of a partially observed MDP).

    State ``s`` is seen as observation ``observations[s]``; states that share an
    observation must share an action distribution. ``None`` means fully observed
    (``observations[s] = s``). Observation ids are ``0 .. max(observations)``.

    Args:
        observations: integer array of shape ``(n_states,)``, or ``None``.
        n_states: the number of states of the MDP.

    Returns:
        The map as an int64 array of shape ``(n_states,)``.

    Example:
        >>> observation_map([0, 0, 1], 3)
        array([0, 0, 1])
        >>> observation_map(None, 2)
        array([0, 1])
    """
    if observations is None:
        return np.arange(n_states, dtype=np.int64)
    array = np.asarray(observations)
    if array.dtype.kind not in "iu":
        raise TypeError(f"observations must be integers, received dtype {array.dtype}")
    if array.shape != (n_states,):
        raise ValueError(
            f"observations must have shape ({n_states},), one per state, received {array.shape}"
        )
    if (array < 0).any():
        state = int(np.flatnonzero(array < 0)[0])
        raise ValueError(f"observations[{state}] = {array[state]}, expected an id >= 0")
    return array.astype(np.int64)


class SurrogateMDP:
    """The probability surrogate MDP of a :class:`TabularMDP`.

    Its action at state ``s`` is a point ``p`` of the simplex; the environment
    samples the task action from ``p``, so ``transition(s, p) = sum_a p_a P[s, a]``
    and ``reward(s, p) = sum_a p_a R[s, a]``. A surrogate policy ``mu`` is
    deterministic: one simplex point per observation, an ``(O, A)`` matrix. With
    no aliasing (the default) observations are states and ``mu`` is ``(S, A)``.
    Under aliasing, states sharing an observation share ``mu``'s row, which is
    the memoryless policy class of a partially observed task
    (:func:`observation_map`); :meth:`task_policy` expands ``mu`` to the
    ``(S, A)`` task policy ``phi . mu``.

    Args:
        mdp: the task MDP.
        observations: optional state -> observation map; ``None`` is fully observed.

    Example:
        >>> from saei.mdp import TabularMDP
        >>> mdp = TabularMDP(
        ...     P=[[[1.0, 0.0], [0.0, 1.0]], [[0.0, 1.0], [0.0, 1.0]]],
        ...     R=[[0.0, 1.0], [0.0, 0.0]], gamma=0.9)
        >>> surrogate = SurrogateMDP(mdp)
        >>> surrogate.reward(0, [0.5, 0.5])
        0.5
        >>> surrogate.optimize().policy[0]
        array([0., 1.])

    Change logs:
     * v0.1.0 - Initially added
    """

    def __init__(self, mdp: TaskMDP, observations: ArrayLike | None = None) -> None:
        if not isinstance(mdp, TaskMDP):
            raise TypeError(f"mdp must be a TabularMDP, received {type(mdp).__name__}")
        self.mdp = mdp
        self.observations: IntArray = observation_map(observations, mdp.n_states)
        self.n_observations = int(self.observations.max()) + 1

    def transition(self, state: int, p: ArrayLike) -> FloatArray:
        """Return the next-state distribution ``sum_a p_a P[state, a, :]``.

        Args:
            state: the current state.
            p: the surrogate action, a probability vector of length ``A``.

        Returns:
            Shape ``(S,)``, a probability vector.

        Example:
            >>> from saei.mdp import TabularMDP
            >>> mdp = TabularMDP(
            ...     P=[[[1.0, 0.0], [0.0, 1.0]], [[0.0, 1.0], [0.0, 1.0]]],
            ...     R=[[0.0, 1.0], [0.0, 0.0]], gamma=0.9)
            >>> mdp.surrogate().transition(1, [1.0, 0.0])
            array([0., 1.])
        """
        s, action = self._check_action(state, p)
        distribution: FloatArray = action @ self.mdp.P[s]
        return distribution

    def reward(self, state: int, p: ArrayLike) -> float:
        """Return the expected reward ``sum_a p_a R[state, a]``.

        Args:
            state: the current state.
            p: the surrogate action, a probability vector of length ``A``.

        Returns:
            The expected reward of one step.

        Example:
            >>> from saei.mdp import TabularMDP
            >>> mdp = TabularMDP(
            ...     P=[[[1.0, 0.0], [0.0, 1.0]], [[0.0, 1.0], [0.0, 1.0]]],
            ...     R=[[0.0, 1.0], [0.0, 0.0]], gamma=0.9)
            >>> mdp.surrogate().reward(0, [0.25, 0.75])
            0.75
        """
        s, action = self._check_action(state, p)
        return float(action @ self.mdp.R[s])

    def task_policy(self, mu: ArrayLike) -> FloatArray:
        """Return ``phi . mu`` as the ``(S, A)`` task policy: row ``s`` is ``mu[observations[s]]``.

        Args:
            mu: surrogate policy, ``(O, A)``, rows on the simplex.

        Returns:
            The task policy matrix, shape ``(S, A)``.

        Example:
            >>> from saei.mdp import TabularMDP
            >>> mdp = TabularMDP(
            ...     P=[[[1.0, 0.0], [0.0, 1.0]], [[0.0, 1.0], [0.0, 1.0]]],
            ...     R=[[0.0, 1.0], [0.0, 0.0]], gamma=0.9)
            >>> mdp.surrogate(observations=[0, 0]).task_policy([[0.5, 0.5]])
            array([[0.5, 0.5],
                   [0.5, 0.5]])
        """
        return self._check_mu(mu)[self.observations]

    def evaluate(self, mu: ArrayLike) -> FloatArray:
        """Return the exact value of the deterministic surrogate policy ``mu``.

        The surrogate chain is built from :meth:`transition` and :meth:`reward`
        at ``p = mu[observations[s]]``, then solved exactly as in
        :meth:`TabularMDP.evaluate` (same termination rule for ``gamma = 1``).

        Args:
            mu: surrogate policy, ``(O, A)``, rows on the simplex.

        Returns:
            ``V_mu``, shape ``(S,)``.

        Example:
            >>> from saei.mdp import TabularMDP
            >>> mdp = TabularMDP(
            ...     P=[[[1.0, 0.0], [0.0, 1.0]], [[0.0, 1.0], [0.0, 1.0]]],
            ...     R=[[0.0, 1.0], [0.0, 0.0]], gamma=0.5)
            >>> mdp.surrogate().evaluate([[0.5, 0.5], [1.0, 0.0]])
            array([0.66666667, 0.        ])
        """
        pi = self.task_policy(mu)
        states = range(self.mdp.n_states)
        chain = np.array([self.transition(s, pi[s]) for s in states])
        rewards = np.array([self.reward(s, pi[s]) for s in states])
        return chain_value(chain, rewards, self.mdp.gamma, self.mdp.terminal)

    def q_value(self, state: int, p: ArrayLike, mu: ArrayLike) -> float:
        """Return ``Q~_mu(state, p)``: take surrogate action ``p`` once, then follow ``mu``.

        ``Q~_mu(s, p) = reward(s, p) + gamma * transition(s, p) @ V_mu``, which is
        linear in ``p``: it equals ``sum_a p_a Q_pi(s, a)`` for ``pi = phi . mu``.

        Args:
            state: the state.
            p: the first surrogate action, a probability vector of length ``A``.
            mu: the surrogate policy followed afterwards, ``(O, A)``.

        Returns:
            The surrogate action value.

        Example:
            >>> from saei.mdp import TabularMDP
            >>> mdp = TabularMDP(
            ...     P=[[[1.0, 0.0], [0.0, 1.0]], [[0.0, 1.0], [0.0, 1.0]]],
            ...     R=[[0.0, 1.0], [0.0, 0.0]], gamma=0.5)
            >>> mdp.surrogate().q_value(0, [0.0, 1.0], [[1.0, 0.0], [1.0, 0.0]])
            1.0
        """
        values = self.evaluate(mu)
        return self.reward(state, p) + self.mdp.gamma * float(self.transition(state, p) @ values)

    def optimize(
        self, *, start: ArrayLike | None = None, tol: float = 1e-10, max_iterations: int = 10_000
    ) -> Solution:
        """Find an optimal surrogate policy by projected-gradient ascent over the simplex.

        Maximises the exact return ``J(mu) = start @ V_mu`` over surrogate
        policies (one simplex point per observation) with the exact gradient
        ``dJ/dmu[o, a] = sum_{s in o} d(s) Q_mu(s, a)``, ``d`` the discounted
        visitation from ``start``, Euclidean projection onto the simplex and an
        Armijo backtracking step (a step whose policy does not terminate, when
        ``gamma = 1``, is rejected; an ill-posed problem raises the same
        ``ValueError`` as the task solvers, see the module docstring). It stops
        when the Frank-Wolfe gap
        ``sum_o max_{p in simplex} <grad[o], p - mu[o]>`` is at most ``tol``, or
        when no step improves ``J`` beyond floating-point rounding.
        The task's value or policy iteration is never called. The default
        ``start`` is uniform over states, so a fully observed optimum is optimal
        from every state; under aliasing pass the start distribution you score
        by (e.g. ``mdp.initial``), since no memoryless policy need be best from
        every state at once.

        Args:
            start: distribution over states weighting the objective, shape ``(S,)``.
            tol: Frank-Wolfe gap at which to stop, > 0.
            max_iterations: the most ascent steps before a ``RuntimeError``.

        Returns:
            A :class:`Solution` with ``policy`` the surrogate policy ``mu`` (``(O, A)``).

        Example:
            >>> from saei.mdp import TabularMDP
            >>> mdp = TabularMDP(
            ...     P=[[[1.0, 0.0], [0.0, 1.0]], [[0.0, 1.0], [0.0, 1.0]]],
            ...     R=[[0.0, 1.0], [0.0, 0.0]], gamma=0.9)
            >>> mdp.surrogate().optimize().V
            array([1., 0.])
        """
        n_states = self.mdp.n_states
        weights = uniform(1, n_states)[0] if start is None else start
        weights = simplex_rows(weights, (n_states,), "start")
        check_tol(tol)
        check_iterations(max_iterations)
        self.mdp._check_well_posed()
        mu = uniform(self.n_observations, self.mdp.n_actions)
        step = 1.0
        for iteration in range(max_iterations + 1):
            values, gradient = self._value_and_gradient(mu, weights)
            gap = float(np.sum(gradient.max(axis=1) - np.sum(gradient * mu, axis=1)))
            if gap <= tol:
                break
            stepped = self._ascent_step(mu, gradient, float(weights @ values), weights, step)
            if stepped is None:
                break
            if iteration == max_iterations:
                raise RuntimeError(
                    f"surrogate optimisation did not reach tol={tol} in {max_iterations} "
                    f"steps (Frank-Wolfe gap {gap})"
                )
            mu, step = stepped
        return Solution(
            values, action_values(self.mdp.P, self.mdp.R, self.mdp.gamma, values), mu, iteration
        )

    def _check_action(self, state: int, p: ArrayLike) -> tuple[int, FloatArray]:
        s = check_state(state, self.mdp.n_states)
        return s, simplex_rows(p, (self.mdp.n_actions,), "p")

    def _check_mu(self, mu: ArrayLike) -> FloatArray:
        return simplex_rows(mu, (self.n_observations, self.mdp.n_actions), "mu")

    def _objective(self, mu: FloatArray, weights: FloatArray) -> float | None:
        """``weights @ V_mu``, or ``None`` when ``mu`` has no value (gamma = 1, no termination)."""
        chain, rewards = policy_chain(self.mdp.P, self.mdp.R, mu[self.observations])
        if not terminates(chain, self.mdp.gamma, self.mdp.terminal):
            return None
        return float(weights @ solve(chain, rewards, self.mdp.gamma, self.mdp.terminal))

    def _value_and_gradient(
        self, mu: FloatArray, weights: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        chain, rewards = policy_chain(self.mdp.P, self.mdp.R, mu[self.observations])
        values = chain_value(chain, rewards, self.mdp.gamma, self.mdp.terminal)
        visits = solve(chain, weights, self.mdp.gamma, self.mdp.terminal, transpose=True)
        state_gradient = visits[:, None] * action_values(
            self.mdp.P, self.mdp.R, self.mdp.gamma, values
        )
        gradient = np.zeros_like(mu)
        np.add.at(gradient, self.observations, state_gradient)
        return values, gradient

    def _ascent_step(
        self,
        mu: FloatArray,
        gradient: FloatArray,
        objective: float,
        weights: FloatArray,
        step: float,
    ) -> tuple[FloatArray, float] | None:
        """One Armijo-backtracked projected-gradient step and the step size it used.

        Returns ``None`` when the predicted ascent falls below the rounding of
        ``objective``: no step can then be seen to improve it.
        """
        resolution = 8.0 * np.finfo(np.float64).eps * max(1.0, abs(objective))
        step = min(2.0 * step, _MAX_STEP)
        while True:
            candidate = project_onto_simplex(mu + step * gradient)
            ascent = float(np.sum(gradient * (candidate - mu)))
            if ascent <= resolution:
                return None
            value = self._objective(candidate, weights)
            if value is not None and value >= objective + _ARMIJO * ascent:
                return candidate, step
            step /= 2.0
