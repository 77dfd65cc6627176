"""Property-test the equivalence theorem, or a claim of your own, on your own MDP family.

Copy this file, replace ``slippery_chains`` with a strategy for your MDPs, and
keep or change the properties. Run it either way:

    python -m pytest examples/property_test_your_mdp.py
    python examples/property_test_your_mdp.py
"""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from saei.mdp import TabularMDP
from saei.testing import mdps, stochastic_policies

LEFT, RIGHT = 0, 1


@st.composite
def slippery_chains(draw: st.DrawFn) -> TabularMDP:
    """Your family: n cells in a row, the last terminal; a move goes the other way w.p. slip.

    With 0 < slip every policy reaches the end, so gamma = 1 is allowed.
    """
    n = draw(st.integers(2, 6))
    slip = draw(st.floats(0.05, 0.45))
    P = np.zeros((n, 2, n))
    for cell in range(n - 1):
        left, right = max(cell - 1, 0), cell + 1
        P[cell, RIGHT, right] += 1.0 - slip
        P[cell, RIGHT, left] += slip
        P[cell, LEFT, left] += 1.0 - slip
        P[cell, LEFT, right] += slip
    P[n - 1, :, n - 1] = 1.0
    R = np.full((n, 2), -1.0)
    R[n - 1] = 0.0
    return TabularMDP(P, R, gamma=draw(st.floats(0.5, 1.0)))


# Your family and saei's generic ones (gamma = 1 needs terminating MDPs).
FAMILY = st.one_of(slippery_chains(), mdps(terminating=True))


@given(st.data())
def test_surrogate_value_equals_task_value(data: st.DataObject) -> None:
    """Theorem, step 1: running p = pi(s) through the sampling env is the task policy pi."""
    mdp = data.draw(FAMILY)
    pi = data.draw(stochastic_policies(mdp))
    np.testing.assert_allclose(mdp.surrogate().evaluate(pi), mdp.evaluate(pi), atol=1e-8)


@given(FAMILY)
def test_surrogate_optimum_is_the_task_optimum(mdp: TabularMDP) -> None:
    """Theorem: optimising over the simplex finds V*, and phi . mu* is optimal for the task."""
    optimum = mdp.value_iteration(tol=1e-10).V
    surrogate = mdp.surrogate()
    mu = surrogate.optimize().policy
    np.testing.assert_allclose(mdp.evaluate(surrogate.task_policy(mu)), optimum, atol=1e-6)


@given(slippery_chains())
def test_my_claim_going_right_is_optimal(mdp: TabularMDP) -> None:
    """A claim of your own: with slip < 1/2, "always right" is optimal in every cell."""
    always_right = np.tile([0.0, 1.0], (mdp.n_states, 1))
    optimum = mdp.value_iteration(tol=1e-10).V
    np.testing.assert_allclose(mdp.evaluate(always_right), optimum, atol=1e-6)


if __name__ == "__main__":
    test_surrogate_value_equals_task_value()
    test_surrogate_optimum_is_the_task_optimum()
    test_my_claim_going_right_is_optimal()
    print("all properties hold")
