"""Tabular MDPs: exact evaluation, value and policy iteration, and the surrogate view.

A :class:`TabularMDP` holds ``P[s, a, s']`` and ``R[s, a]``. A policy is an
``(S, A)`` matrix whose rows are probability vectors, so stochastic and
deterministic (one-hot) policies are handled alike and values are computed
exactly by a linear solve. :meth:`TabularMDP.surrogate` gives the probability
surrogate MDP of the SAEI paper, whose action at a state is a point of the
simplex; :meth:`SurrogateMDP.optimize` maximises its return over the simplex
itself, so the equivalence theorem can be checked to machine precision.

Terminal states are absorbing with zero reward: a state is terminal exactly
when every action leaves it in place with reward 0. Their value is 0.

Undiscounted problems (``gamma = 1``) are stochastic shortest-path problems. A
policy is *proper* when it reaches a terminal state with probability 1 from
every state; only proper policies have a value (:meth:`TabularMDP.evaluate`
refuses the others), and the three solvers (:meth:`TabularMDP.value_iteration`,
:meth:`TabularMDP.policy_iteration`, :meth:`SurrogateMDP.optimize`) all return
``V*(s) = max`` over proper policies, with a proper optimal policy. This is
well posed under two assumptions, checked before any of them solves:

1. some policy is proper (equivalently the uniform policy is: every state can
   reach a terminal state under some actions);
2. no policy can collect positive reward forever without terminating (every
   recurrent loop that avoids the terminal states has average reward <= 0).

The standard stochastic-shortest-path assumption (Bertsekas & Tsitsiklis) asks
for a negative average reward on every such loop, and then ``V*`` is also the
optimum over all policies; loops of zero reward (FrozenLake's walls, a
"wait" action) are allowed here, the weaker conditions of Bertsekas & Yu
(2016): looping forever is not a policy with a value, so it never wins. Where
an assumption fails, every solver raises the same ``ValueError`` saying which,
and from which state.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike, NDArray

from saei.simplex import project_onto_simplex

__all__ = [
    "PROBABILITY_ATOL",
    "FactoredSurrogateMDP",
    "Solution",
    "SurrogateMDP",
    "TabularMDP",
    "observation_map",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Tolerance on ``|sum - 1|`` for every probability vector this module accepts.
PROBABILITY_ATOL = 1e-8
# Relative margin a policy-iteration step must beat to count as an improvement;
# it absorbs the rounding of the linear solve so ties do not cycle.
_IMPROVEMENT_RTOL = 1e-10
# Armijo constant and largest step of the projected-gradient ascent in SurrogateMDP.optimize.
_ARMIJO = 1e-4
_MAX_STEP = 1e12


def _index(idx: tuple[int, ...]) -> str:
    return ", ".join(str(i) for i in idx)


def _first(mask: NDArray[np.bool_]) -> tuple[int, ...]:
    return tuple(int(i) for i in np.argwhere(mask)[0])


def _as_real_array(value: ArrayLike, name: str) -> FloatArray:
    array = np.asarray(value)
    if array.dtype.kind not in "iuf":
        raise TypeError(f"{name} must be an array of real numbers, received dtype {array.dtype}")
    return np.array(array, dtype=np.float64)


def _check_finite(array: FloatArray, name: str) -> None:
    bad = ~np.isfinite(array)
    if bad.any():
        idx = _first(bad)
        raise ValueError(f"{name}[{_index(idx)}] = {array[idx]}, expected a finite number")


def _check_shape(array: FloatArray, shape: tuple[int, ...], name: str) -> None:
    if array.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, received shape {array.shape}")


def _check_simplex_rows(array: FloatArray, name: str) -> None:
    """Raise ValueError naming the first entry or row that is not a probability vector."""
    _check_finite(array, name)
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


def _simplex_rows(value: ArrayLike, shape: tuple[int, ...], name: str) -> FloatArray:
    array = _as_real_array(value, name)
    _check_shape(array, shape, name)
    _check_simplex_rows(array, name)
    return array


def _check_gamma(gamma: object) -> float:
    if isinstance(gamma, bool) or not isinstance(gamma, numbers.Real):
        raise TypeError(f"gamma must be a real number, received {gamma!r}")
    if not 0.0 <= float(gamma) <= 1.0:
        raise ValueError(f"gamma must be in [0, 1], received {gamma!r}")
    return float(gamma)


def _check_tol(tol: object) -> None:
    if isinstance(tol, bool) or not isinstance(tol, numbers.Real):
        raise TypeError(f"tol must be a real number, received {tol!r}")
    if not (np.isfinite(float(tol)) and float(tol) > 0):
        raise ValueError(f"tol must be finite and > 0, received {tol!r}")


def _check_iterations(max_iterations: object) -> None:
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, numbers.Integral):
        raise TypeError(f"max_iterations must be an integer, received {max_iterations!r}")
    if max_iterations < 1:
        raise ValueError(f"max_iterations must be >= 1, received {max_iterations!r}")


def _check_state(state: object, n_states: int) -> int:
    if isinstance(state, bool) or not isinstance(state, numbers.Integral):
        raise TypeError(f"state must be an integer, received {state!r}")
    if not 0 <= int(state) < n_states:
        raise ValueError(f"state must be in [0, {n_states}), received {state!r}")
    return int(state)


def _read_only(array: FloatArray) -> FloatArray:
    array.setflags(write=False)
    return array


def _one_hot(indices: IntArray, n: int) -> FloatArray:
    return np.eye(n, dtype=np.float64)[indices]


def _uniform(rows: int, n: int) -> FloatArray:
    return np.full((rows, n), 1.0 / n)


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


@dataclass(frozen=True)
class Solution:
    """The result of :meth:`TabularMDP.value_iteration`, ``policy_iteration`` or ``optimize``.

    Attributes:
        V: state values, shape ``(S,)``.
        Q: action values ``R + gamma * P @ V``, shape ``(S, A)``.
        policy: the policy found, rows on the simplex: ``(S, A)`` for the task
            solvers (greedy one-hot for value iteration), ``(O, A)`` for
            :meth:`SurrogateMDP.optimize` (one row per observation).
        iterations: sweeps, improvement steps or ascent steps taken.

    Example:
        >>> solution = TabularMDP([[[1.0]]], [[1.0]], gamma=0.5).value_iteration()
        >>> solution.V.round(6), solution.policy
        (array([2.]), array([[1.]]))
    """

    V: FloatArray
    Q: FloatArray
    policy: FloatArray
    iterations: int


class TabularMDP:
    """A finite MDP with exact policy evaluation, value iteration and policy iteration.

    ``P[s, a, s']`` is the probability of moving to ``s'`` after action ``a`` in
    state ``s``, ``R[s, a]`` the expected reward of that step, ``gamma`` the
    discount and ``initial`` the start distribution (default: state 0).
    Terminal states are absorbing with zero reward: ``s`` is terminal when
    ``P[s, a, s] = 1`` and ``R[s, a] = 0`` for every ``a``; :attr:`terminal`
    marks them and their value is 0. With ``gamma = 1`` a policy has a value only
    if it reaches a terminal state with probability 1 from every state, and the
    solvers need the assumptions of the module docstring.

    Args:
        P: transition probabilities, shape ``(S, A, S)``, rows summing to 1.
        R: expected rewards, shape ``(S, A)``, finite.
        gamma: discount in ``[0, 1]``.
        initial: start distribution, shape ``(S,)``; ``None`` starts in state 0.

    Example:
        >>> mdp = TabularMDP(P=[[[0.0, 1.0]], [[0.0, 1.0]]], R=[[1.0], [0.0]], gamma=1.0)
        >>> mdp.terminal
        array([False,  True])
        >>> mdp.evaluate([[1.0], [1.0]])
        array([1., 0.])

    Change logs:
     * v0.1.0 - Initially added
     * v0.1.0 - With ``gamma = 1`` the solvers check the stochastic-shortest-path assumptions and
       agree on the best proper value
    """

    def __init__(
        self, P: ArrayLike, R: ArrayLike, gamma: float, initial: ArrayLike | None = None
    ) -> None:
        transitions = _as_real_array(P, "P")
        shape = transitions.shape
        if transitions.ndim != 3 or shape[0] != shape[2] or 0 in shape:
            raise ValueError(f"P must have shape (S, A, S) with S, A >= 1, received shape {shape}")
        n_states, n_actions = shape[:2]
        _check_simplex_rows(transitions, "P")
        rewards = _as_real_array(R, "R")
        _check_shape(rewards, (n_states, n_actions), "R")
        _check_finite(rewards, "R")
        start = np.eye(n_states)[0] if initial is None else initial
        self.P: FloatArray = _read_only(transitions)
        self.R: FloatArray = _read_only(rewards)
        self.gamma: float = _check_gamma(gamma)
        self.initial: FloatArray = _read_only(_simplex_rows(start, (n_states,), "initial"))
        stays = np.diagonal(transitions, axis1=0, axis2=2).T >= 1.0 - PROBABILITY_ATOL
        self.terminal: NDArray[np.bool_] = np.all(stays & (rewards == 0.0), axis=1)
        self.terminal.setflags(write=False)

    @property
    def n_states(self) -> int:
        """The number of states ``S``."""
        return int(self.P.shape[0])

    @property
    def n_actions(self) -> int:
        """The number of actions ``A``."""
        return int(self.P.shape[1])

    def __repr__(self) -> str:
        return (
            f"TabularMDP(n_states={self.n_states}, n_actions={self.n_actions}, "
            f"gamma={self.gamma}, terminal={np.flatnonzero(self.terminal).tolist()})"
        )

    @classmethod
    def from_env(cls, env: gym.Env[Any, Any], gamma: float = 1.0) -> TabularMDP:
        """Build the MDP of a Gymnasium toy-text env from its transition table ``P``.

        Works for envs whose unwrapped form has ``P[s][a] = [(prob, next_state,
        reward, terminated), ...]`` and ``initial_state_distrib``: FrozenLake,
        Taxi, CliffWalking. Rewards become their expectation. A state entered by
        a terminating transition becomes terminal (absorbing, zero reward), which
        needs every transition into it to terminate.

        Args:
            env: the env, wrapped or not, with ``Discrete`` spaces starting at 0.
            gamma: discount of the MDP; 1 (the default) is the env's own return.

        Returns:
            The equivalent :class:`TabularMDP`.

        Example:
            >>> mdp = TabularMDP.from_env(gym.make("FrozenLake-v1"))
            >>> mdp.n_states, mdp.n_actions, int(mdp.terminal.sum())
            (16, 4, 5)
        """
        base = env.unwrapped
        table = getattr(base, "P", None)
        start = getattr(base, "initial_state_distrib", None)
        if not isinstance(table, dict) or start is None:
            raise TypeError(
                "from_env needs a toy-text env with a transition table P "
                "(P[s][a] = [(prob, next_state, reward, terminated), ...]) and "
                f"initial_state_distrib; {type(base).__name__} lacks them"
            )
        if getattr(base, "fickle_passenger", False):
            raise ValueError(
                "fickle_passenger=True changes destinations outside P, so P does not "
                "describe this env; expected fickle_passenger=False"
            )
        n_states = _discrete_size(env.observation_space, "observation_space")
        n_actions = _discrete_size(env.action_space, "action_space")
        initial = _simplex_rows(start, (n_states,), "initial_state_distrib")
        P, R, terminal = _tabulate(table, initial, n_actions)
        P[terminal] = np.eye(n_states)[terminal][:, None, :]
        R[terminal] = 0.0
        return cls(P, R, gamma, initial)

    def evaluate(self, policy: ArrayLike) -> FloatArray:
        """Return the exact value ``V_pi`` of a stochastic policy by a linear solve.

        Solves ``V = r_pi + gamma * P_pi V`` on the non-terminal states (terminal
        values are 0). With ``gamma = 1`` the policy must reach a terminal state
        with probability 1 from every state, otherwise a ``ValueError`` names a
        state from which no terminal state is reachable.

        Args:
            policy: ``(S, A)`` matrix, row ``s`` the action distribution at ``s``.

        Returns:
            ``V``, shape ``(S,)``.

        Example:
            >>> mdp = TabularMDP([[[0.5, 0.5]], [[0.0, 1.0]]], [[-1.0], [0.0]], gamma=1.0)
            >>> mdp.evaluate([[1.0], [1.0]])
            array([-2.,  0.])
        """
        pi = self._check_policy(policy)
        return self._chain_value(*self._policy_chain(pi))

    def q_values(self, policy: ArrayLike) -> FloatArray:
        """Return the exact action values ``Q_pi(s, a) = R[s, a] + gamma * P[s, a] @ V_pi``.

        Args:
            policy: ``(S, A)`` policy matrix, as for :meth:`evaluate`.

        Returns:
            ``Q``, shape ``(S, A)``; ``policy[s] @ Q[s] == V_pi[s]``.

        Example:
            >>> mdp = TabularMDP(
            ...     P=[[[1.0, 0.0], [0.0, 1.0]], [[0.0, 1.0], [0.0, 1.0]]],
            ...     R=[[0.0, 1.0], [0.0, 0.0]], gamma=0.5)
            >>> mdp.q_values([[0.0, 1.0], [1.0, 0.0]])
            array([[0.5, 1. ],
                   [0. , 0. ]])
        """
        return self._q_from_values(self.evaluate(policy))

    def value_iteration(self, tol: float = 1e-10, max_iterations: int = 100_000) -> Solution:
        """Compute ``V*`` by value iteration and return it with ``Q*`` and a greedy policy.

        Stops once the sweep change ``delta`` guarantees ``max|V - V*| <= tol``
        (``delta * gamma / (1 - gamma) <= tol``); with ``gamma = 1`` it stops when
        ``delta <= tol``, which is a convergence test, not a bound.

        With ``gamma = 1`` the problem is first checked (see the module
        docstring; ``ValueError`` where it is ill-posed), the sweeps start from
        the value of the uniform policy, a lower bound on ``V*`` from which they
        converge to the best proper value even with zero-reward loops, and the
        greedy policy is chosen proper among the (near-)greedy actions.

        Args:
            tol: the accuracy wanted, > 0.
            max_iterations: the most sweeps before a ``RuntimeError``.

        Returns:
            A :class:`Solution`; ``policy`` is greedy in ``Q`` (one-hot, lowest index on ties).

        Example:
            >>> mdp = TabularMDP(
            ...     P=[[[1.0, 0.0], [0.0, 1.0]], [[0.0, 1.0], [0.0, 1.0]]],
            ...     R=[[0.0, 1.0], [0.0, 0.0]], gamma=0.9)
            >>> solution = mdp.value_iteration()
            >>> solution.V.round(6), solution.policy
            (array([1., 0.]), array([[0., 1.],
                   [1., 0.]]))
        """
        _check_tol(tol)
        _check_iterations(max_iterations)
        factor = 1.0 if self.gamma == 1.0 else self.gamma / (1.0 - self.gamma)
        values = np.zeros(self.n_states)
        if self.gamma == 1.0:
            self._check_well_posed()
            values = self._chain_value(*self._policy_chain(_uniform(self.n_states, self.n_actions)))
        for iteration in range(1, max_iterations + 1):
            q = self._q_from_values(values)
            new_values = q.max(axis=1)
            delta = float(np.max(np.abs(new_values - values)))
            values = new_values
            if delta * factor <= tol:
                q = self._q_from_values(values)
                return Solution(values, q, self._greedy_policy(q, tol), iteration)
        raise RuntimeError(
            f"value iteration did not reach tol={tol} in {max_iterations} sweeps "
            f"(last change {delta}); with gamma=1 V* may be unbounded"
        )

    def policy_iteration(self, max_iterations: int = 1_000) -> Solution:
        """Compute an optimal policy by policy iteration with exact evaluation.

        Starts from the uniform policy and, at every state, switches to a greedy
        action only when it beats the current value by more than rounding; this
        keeps proper policies proper when ``gamma = 1`` (unless some loop gains
        reward forever: then the problem is ill-posed and a ``ValueError`` says
        so, see the module docstring) and makes ties stop the loop. Rows where
        no action ever improved keep the uniform distribution.

        Args:
            max_iterations: the most improvement steps before a ``RuntimeError``.

        Returns:
            A :class:`Solution` with the exact ``V`` of the final policy.

        Example:
            >>> mdp = TabularMDP(
            ...     P=[[[1.0, 0.0], [0.0, 1.0]], [[0.0, 1.0], [0.0, 1.0]]],
            ...     R=[[0.0, 1.0], [0.0, 0.0]], gamma=0.9)
            >>> mdp.policy_iteration().V
            array([1., 0.])
        """
        _check_iterations(max_iterations)
        self._check_some_policy_is_proper()
        pi = _uniform(self.n_states, self.n_actions)
        for iteration in range(1, max_iterations + 1):
            chain, rewards = self._policy_chain(pi)
            if not self._terminates(chain):
                # A strict improvement of a proper policy that never terminates
                # gains reward on average along its loop: the return is unbounded.
                raise self._unbounded(self._trapped_state(chain))
            values = self._solve(chain, rewards)
            q = self._q_from_values(values)
            improves = q.max(axis=1) > values + _IMPROVEMENT_RTOL * (1.0 + np.abs(values))
            if not improves.any():
                return Solution(values, q, pi, iteration)
            pi = np.where(improves[:, None], _one_hot(q.argmax(axis=1), self.n_actions), pi)
        raise RuntimeError(f"policy iteration did not converge in {max_iterations} steps")

    def surrogate(self, observations: ArrayLike | None = None) -> SurrogateMDP:
        """Return the probability surrogate MDP (see :class:`SurrogateMDP`).

        Args:
            observations: optional state -> observation map (aliasing); see
                :func:`observation_map`.

        Returns:
            The :class:`SurrogateMDP` of this MDP.

        Example:
            >>> mdp = TabularMDP(
            ...     P=[[[1.0, 0.0], [0.0, 1.0]], [[0.0, 1.0], [0.0, 1.0]]],
            ...     R=[[0.0, 1.0], [0.0, 0.0]], gamma=0.9)
            >>> mdp.surrogate().transition(0, [0.25, 0.75])
            array([0.25, 0.75])
        """
        return SurrogateMDP(self, observations)

    def _check_policy(self, policy: ArrayLike) -> FloatArray:
        return _simplex_rows(policy, (self.n_states, self.n_actions), "policy")

    def _policy_chain(self, pi: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(P_pi, r_pi)``: the Markov chain and rewards a policy matrix induces."""
        return np.einsum("sa,sat->st", pi, self.P), np.einsum("sa,sa->s", pi, self.R)

    def _q_from_values(self, values: FloatArray) -> FloatArray:
        return self.R + self.gamma * (self.P @ values)

    def _trapped_state(self, chain: FloatArray) -> int | None:
        """The first state from which ``chain`` never reaches a terminal state, if any."""
        reaches = self.terminal.copy()
        edges = chain > 0.0
        while True:
            grown = reaches | (edges & reaches).any(axis=1)
            if (grown == reaches).all():
                break
            reaches = grown
        trapped = np.flatnonzero(~reaches)
        return int(trapped[0]) if trapped.size else None

    def _solve(self, chain: FloatArray, rhs: FloatArray, *, transpose: bool = False) -> FloatArray:
        """Solve ``(I - gamma * chain) x = rhs`` (or its transpose) on the non-terminal states."""
        live = ~self.terminal
        system = np.eye(int(live.sum())) - self.gamma * chain[np.ix_(live, live)]
        solution = np.zeros(self.n_states)
        solution[live] = np.linalg.solve(system.T if transpose else system, rhs[live])
        return solution

    def _check_some_policy_is_proper(self) -> None:
        """With gamma = 1: ValueError unless the uniform policy (hence some policy) is proper."""
        if self.gamma < 1.0:
            return
        chain, _ = self._policy_chain(_uniform(self.n_states, self.n_actions))
        state = self._trapped_state(chain)
        if state is not None:
            raise ValueError(
                f"with gamma=1 the problem is ill-posed: no policy terminates from state "
                f"{state} (no terminal, absorbing zero-reward, state is reachable from it "
                "under any actions), so no policy has a value there; expected every state "
                "to reach a terminal state under some policy, or gamma < 1"
            )

    def _unbounded(self, state: int | None) -> ValueError:
        return ValueError(
            f"with gamma=1 the problem is ill-posed: from state {state} a policy can "
            "collect positive reward forever without terminating, so the best return is "
            "unbounded; expected every loop that avoids the terminal states to have "
            "average reward <= 0 (the stochastic-shortest-path assumption), or gamma < 1"
        )

    def _check_well_posed(self) -> None:
        """With gamma = 1: the two assumptions of the module docstring, or ``ValueError``.

        Policy iteration from the uniform policy checks the second: it meets a
        policy that never terminates exactly when some loop gains reward on
        average (and it raises the error then).
        """
        if self.gamma == 1.0:
            self.policy_iteration()

    def _greedy_policy(self, q: FloatArray, tol: float) -> FloatArray:
        """A one-hot policy greedy in ``q`` (lowest index on ties), proper when gamma = 1.

        With ``gamma = 1`` the first greedy action may loop forever where
        another (near-)greedy one terminates (a zero-reward loop ties with the
        exit): then the actions within rounding of the best are searched for a
        proper choice, built backwards from the terminal states.
        """
        best = q.argmax(axis=1)
        greedy = _one_hot(best, self.n_actions)
        if self.gamma < 1.0 or self._terminates(self._policy_chain(greedy)[0]):
            return greedy
        top = q.max(axis=1, keepdims=True)
        slack = np.maximum(tol, _IMPROVEMENT_RTOL * (1.0 + np.abs(top)))
        candidate = q >= top - slack
        # Almost-sure reachability: shrink the region W until every state of W can
        # reach a terminal state with candidate actions that never leave W.
        region = np.ones(self.n_states, dtype=bool)
        while True:
            allowed = candidate & ~(self.P[:, :, ~region] > 0.0).any(axis=2)
            done = self.terminal.copy()
            choice = best.copy()
            while True:
                steps = allowed & ~done[:, None] & (self.P[:, :, done] > 0.0).any(axis=2)
                new = steps.any(axis=1) & region
                if not new.any():
                    break
                choice[new] = steps[new].argmax(axis=1)
                done |= new
            if (done == region).all() or not (done & region).any():
                break
            region = done & region
        if not done.all():  # rounding hid the proper optimum: keep the plain greedy policy
            return greedy
        return _one_hot(choice, self.n_actions)

    def _terminates(self, chain: FloatArray) -> bool:
        return self.gamma < 1.0 or self._trapped_state(chain) is None

    def _chain_value(self, chain: FloatArray, rewards: FloatArray) -> FloatArray:
        """The value of the Markov reward process ``(chain, rewards)``; ValueError if undefined."""
        if not self._terminates(chain):
            state = self._trapped_state(chain)
            raise ValueError(
                f"the policy does not terminate from state {state}: with gamma=1 no terminal "
                "(absorbing, zero-reward) state is reachable from it, so its value is "
                "undefined; expected a policy that terminates with probability 1, or gamma < 1"
            )
        return self._solve(chain, rewards)


def _discrete_size(space: gym.Space[Any], name: str) -> int:
    if not isinstance(space, gym.spaces.Discrete) or int(space.start) != 0:
        raise TypeError(f"from_env needs {name} Discrete(n) starting at 0, received {space}")
    return int(space.n)


def _reachable(start: FloatArray, src: IntArray, dst: IntArray) -> NDArray[np.bool_]:
    """States reachable from the support of ``start`` along the edges ``src -> dst``."""
    reached = start > 0
    while True:
        grown = reached.copy()
        grown[dst[reached[src]]] = True
        if (grown == reached).all():
            return reached
        reached = grown


def _tabulate(
    table: dict[int, dict[int, list[tuple[float, int, float, bool]]]],
    start: FloatArray,
    n_actions: int,
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Turn a toy-text table into ``(P, R, terminal)``; terminal rows stay as the env has them.

    A state is terminal when some transition enters it with ``terminated=True``;
    every transition into it from a state the env can reach must then terminate.
    """
    n_states = start.shape[0]
    rows = [
        (s, a, prob, int(nxt), reward, bool(done))
        for s in range(n_states)
        for a in range(n_actions)
        for prob, nxt, reward, done in table[s][a]
    ]
    src, act, prob, dst, reward, done = (np.array(column) for column in zip(*rows, strict=True))
    P = np.zeros((n_states, n_actions, n_states))
    R = np.zeros((n_states, n_actions))
    np.add.at(P, (src, act, dst), prob)
    np.add.at(R, (src, act), prob * reward)
    terminal = np.zeros(n_states, dtype=bool)
    terminal[dst[done]] = True
    live = ~terminal[src] & ~done
    clash = live & terminal[dst] & _reachable(start, src[live], dst[live])[src]
    if clash.any():
        i = int(np.flatnonzero(clash)[0])
        raise ValueError(
            f"state {dst[i]} is entered with terminated=True and also with terminated=False "
            f"(from state {src[i]}, action {act[i]}); expected termination to depend on "
            "the next state only"
        )
    return P, R, terminal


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

    def __init__(self, mdp: TabularMDP, observations: ArrayLike | None = None) -> None:
        if not isinstance(mdp, TabularMDP):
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
        return self.mdp._chain_value(chain, rewards)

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
            >>> mdp = TabularMDP(
            ...     P=[[[1.0, 0.0], [0.0, 1.0]], [[0.0, 1.0], [0.0, 1.0]]],
            ...     R=[[0.0, 1.0], [0.0, 0.0]], gamma=0.9)
            >>> mdp.surrogate().optimize().V
            array([1., 0.])
        """
        n_states = self.mdp.n_states
        weights = _uniform(1, n_states)[0] if start is None else start
        weights = _simplex_rows(weights, (n_states,), "start")
        _check_tol(tol)
        _check_iterations(max_iterations)
        self.mdp._check_well_posed()
        mu = _uniform(self.n_observations, self.mdp.n_actions)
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
        return Solution(values, self.mdp._q_from_values(values), mu, iteration)

    def _check_action(self, state: int, p: ArrayLike) -> tuple[int, FloatArray]:
        s = _check_state(state, self.mdp.n_states)
        return s, _simplex_rows(p, (self.mdp.n_actions,), "p")

    def _check_mu(self, mu: ArrayLike) -> FloatArray:
        return _simplex_rows(mu, (self.n_observations, self.mdp.n_actions), "mu")

    def _objective(self, mu: FloatArray, weights: FloatArray) -> float | None:
        """``weights @ V_mu``, or ``None`` when ``mu`` has no value (gamma = 1, no termination)."""
        chain, rewards = self.mdp._policy_chain(mu[self.observations])
        if not self.mdp._terminates(chain):
            return None
        return float(weights @ self.mdp._solve(chain, rewards))

    def _value_and_gradient(
        self, mu: FloatArray, weights: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        chain, rewards = self.mdp._policy_chain(mu[self.observations])
        values = self.mdp._chain_value(chain, rewards)
        visits = self.mdp._solve(chain, weights, transpose=True)
        state_gradient = visits[:, None] * self.mdp._q_from_values(values)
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
        s = _check_state(state, self.mdp.n_states)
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
        _check_iterations(max_iterations)
        mu = np.concatenate([_uniform(self.mdp.n_states, n) for n in self.nvec], axis=1)
        for iteration in range(1, max_iterations + 1):
            values = self.evaluate(mu)
            q = self.mdp._q_from_values(values)
            improves = q.max(axis=1) > values + _IMPROVEMENT_RTOL * (1.0 + np.abs(values))
            if not improves.any():
                return Solution(values, q, mu, iteration)
            best = self._indices[q.argmax(axis=1)]  # (S, k): the best vertex of each state
            vertex = np.concatenate(
                [_one_hot(best[:, i], n) for i, n in enumerate(self.nvec)], axis=1
            )
            mu = np.where(improves[:, None], vertex, mu)
        raise RuntimeError(f"policy iteration did not converge in {max_iterations} steps")

    def _check_mu(self, mu: ArrayLike) -> FloatArray:
        blocks = _as_real_array(mu, "mu")
        _check_shape(blocks, (self.mdp.n_states, self.size), "mu")
        for i, (lo, hi) in enumerate(zip(self.offsets[:-1], self.offsets[1:], strict=True)):
            _check_simplex_rows(blocks[:, lo:hi], f"mu block {i}")
        return blocks
