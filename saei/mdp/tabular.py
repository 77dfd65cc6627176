"""Tabular MDPs: exact evaluation, value iteration and policy iteration.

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

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike, NDArray

from saei.mdp._chain import (
    Solution,
    action_values,
    chain_value,
    policy_chain,
    solve,
    terminates,
    trapped_state,
)
from saei.mdp._checks import (
    IMPROVEMENT_RTOL,
    PROBABILITY_ATOL,
    FloatArray,
    IntArray,
    as_real_array,
    check_finite,
    check_gamma,
    check_iterations,
    check_shape,
    check_simplex_rows,
    check_tol,
    one_hot,
    read_only,
    simplex_rows,
    uniform,
)
from saei.mdp.surrogate import SurrogateMDP

__all__ = ["TabularMDP"]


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
        transitions = as_real_array(P, "P")
        shape = transitions.shape
        if transitions.ndim != 3 or shape[0] != shape[2] or 0 in shape:
            raise ValueError(f"P must have shape (S, A, S) with S, A >= 1, received shape {shape}")
        n_states, n_actions = shape[:2]
        check_simplex_rows(transitions, "P")
        rewards = as_real_array(R, "R")
        check_shape(rewards, (n_states, n_actions), "R")
        check_finite(rewards, "R")
        start = np.eye(n_states)[0] if initial is None else initial
        self.P: FloatArray = read_only(transitions)
        self.R: FloatArray = read_only(rewards)
        self.gamma: float = check_gamma(gamma)
        self.initial: FloatArray = read_only(simplex_rows(start, (n_states,), "initial"))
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
        initial = simplex_rows(start, (n_states,), "initial_state_distrib")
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
        return chain_value(*policy_chain(self.P, self.R, pi), self.gamma, self.terminal)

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
        return action_values(self.P, self.R, self.gamma, self.evaluate(policy))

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
        check_tol(tol)
        check_iterations(max_iterations)
        factor = 1.0 if self.gamma == 1.0 else self.gamma / (1.0 - self.gamma)
        values = np.zeros(self.n_states)
        if self.gamma == 1.0:
            self._check_well_posed()
            uniform_chain = policy_chain(self.P, self.R, uniform(self.n_states, self.n_actions))
            values = chain_value(*uniform_chain, self.gamma, self.terminal)
        for iteration in range(1, max_iterations + 1):
            q = action_values(self.P, self.R, self.gamma, values)
            new_values = q.max(axis=1)
            delta = float(np.max(np.abs(new_values - values)))
            values = new_values
            if delta * factor <= tol:
                q = action_values(self.P, self.R, self.gamma, values)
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
        check_iterations(max_iterations)
        self._check_some_policy_is_proper()
        pi = uniform(self.n_states, self.n_actions)
        for iteration in range(1, max_iterations + 1):
            chain, rewards = policy_chain(self.P, self.R, pi)
            if not terminates(chain, self.gamma, self.terminal):
                # A strict improvement of a proper policy that never terminates
                # gains reward on average along its loop: the return is unbounded.
                raise self._unbounded(trapped_state(chain, self.terminal))
            values = solve(chain, rewards, self.gamma, self.terminal)
            q = action_values(self.P, self.R, self.gamma, values)
            improves = q.max(axis=1) > values + IMPROVEMENT_RTOL * (1.0 + np.abs(values))
            if not improves.any():
                return Solution(values, q, pi, iteration)
            pi = np.where(improves[:, None], one_hot(q.argmax(axis=1), self.n_actions), pi)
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
        return simplex_rows(policy, (self.n_states, self.n_actions), "policy")

    def _check_some_policy_is_proper(self) -> None:
        """With gamma = 1: ValueError unless the uniform policy (hence some policy) is proper."""
        if self.gamma < 1.0:
            return
        chain, _ = policy_chain(self.P, self.R, uniform(self.n_states, self.n_actions))
        state = trapped_state(chain, self.terminal)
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
        greedy = one_hot(best, self.n_actions)
        if terminates(policy_chain(self.P, self.R, greedy)[0], self.gamma, self.terminal):
            return greedy
        top = q.max(axis=1, keepdims=True)
        slack = np.maximum(tol, IMPROVEMENT_RTOL * (1.0 + np.abs(top)))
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
        return one_hot(choice, self.n_actions)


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
