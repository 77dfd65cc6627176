"""The Markov chain a policy induces, solved exactly, and the :class:`Solution` solvers return.

A chain is an ``(S, S)`` matrix whose row ``s`` is the next-state
distribution from ``s``, with ``(S,)`` rewards. Terminal states (``terminal``,
absorbing with zero reward) have value 0, so only the live states enter the
linear solve. With ``gamma = 1`` a chain has a value only if it reaches a
terminal state with probability 1 from every state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from saei.mdp._checks import FloatArray

BoolArray = NDArray[np.bool_]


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
        >>> from saei.mdp import TabularMDP
        >>> solution = TabularMDP([[[1.0]]], [[1.0]], gamma=0.5).value_iteration()
        >>> solution.V.round(6), solution.policy
        (array([2.]), array([[1.]]))
    """

    V: FloatArray
    Q: FloatArray
    policy: FloatArray
    iterations: int


def policy_chain(P: FloatArray, R: FloatArray, pi: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(P_pi, r_pi)``: the chain and rewards of policy matrix ``pi`` (``(S, A)``)."""
    return np.einsum("sa,sat->st", pi, P), np.einsum("sa,sa->s", pi, R)


def action_values(P: FloatArray, R: FloatArray, gamma: float, values: FloatArray) -> FloatArray:
    """``Q = R + gamma * P @ V``, shape ``(S, A)``."""
    q: FloatArray = R + gamma * (P @ values)
    return q


def trapped_state(chain: FloatArray, terminal: BoolArray) -> int | None:
    """The first state from which ``chain`` never reaches a terminal state, if any."""
    reaches = terminal.copy()
    edges = chain > 0.0
    while True:
        grown = reaches | (edges & reaches).any(axis=1)
        if (grown == reaches).all():
            break
        reaches = grown
    trapped = np.flatnonzero(~reaches)
    return int(trapped[0]) if trapped.size else None


def terminates(chain: FloatArray, gamma: float, terminal: BoolArray) -> bool:
    """Whether ``chain`` has a value: ``gamma < 1``, or every state reaches a terminal one."""
    return gamma < 1.0 or trapped_state(chain, terminal) is None


def solve(
    chain: FloatArray,
    rhs: FloatArray,
    gamma: float,
    terminal: BoolArray,
    *,
    transpose: bool = False,
) -> FloatArray:
    """Solve ``(I - gamma * chain) x = rhs`` (or its transpose) on the non-terminal states."""
    live = ~terminal
    system = np.eye(int(live.sum())) - gamma * chain[np.ix_(live, live)]
    solution = np.zeros(chain.shape[0])
    solution[live] = np.linalg.solve(system.T if transpose else system, rhs[live])
    return solution


def chain_value(
    chain: FloatArray, rewards: FloatArray, gamma: float, terminal: BoolArray
) -> FloatArray:
    """The value of the Markov reward process ``(chain, rewards)``; ValueError if undefined."""
    if not terminates(chain, gamma, terminal):
        state = trapped_state(chain, terminal)
        raise ValueError(
            f"the policy does not terminate from state {state}: with gamma=1 no terminal "
            "(absorbing, zero-reward) state is reachable from it, so its value is "
            "undefined; expected a policy that terminates with probability 1, or gamma < 1"
        )
    return solve(chain, rewards, gamma, terminal)
