"""TabularMDP: validation, exact evaluation, value/policy iteration, from_env."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from saei.mdp import Solution, SurrogateMDP, TabularMDP, observation_map
from saei.testing import mdps, stochastic_policies

# Every generated MDP, discounted ones and gamma = 1 ones where all policies terminate.
ANY_MDP = st.one_of(mdps(), mdps(terminating=True))


def chain(gamma: float = 0.9) -> TabularMDP:
    """State 0: action 0 stays (reward 0), action 1 moves to terminal state 1 (reward 1)."""
    return TabularMDP(
        P=[[[1.0, 0.0], [0.0, 1.0]], [[0.0, 1.0], [0.0, 1.0]]],
        R=[[0.0, 1.0], [0.0, 0.0]],
        gamma=gamma,
    )


def looping(gamma: float = 1.0) -> TabularMDP:
    """State 0 reaches terminal state 2; state 1 loops on itself forever (reward -1)."""
    P = np.zeros((3, 1, 3))
    P[0, 0, 2] = P[1, 0, 1] = P[2, 0, 2] = 1.0
    return TabularMDP(P, [[-1.0], [-1.0], [0.0]], gamma)


# --- construction and validation -------------------------------------------------

GOOD_P = [[[1.0, 0.0]], [[0.0, 1.0]]]
GOOD_R = [[1.0], [0.0]]


@pytest.mark.parametrize(
    ("P", "R", "gamma", "initial", "error", "match"),
    [
        ([[1.0]], GOOD_R, 0.9, None, ValueError, r"P must have shape \(S, A, S\).*\(1, 1\)"),
        (np.ones((2, 1, 3)) / 3, GOOD_R, 0.9, None, ValueError, r"received shape \(2, 1, 3\)"),
        (np.ones((0, 1, 0)), GOOD_R, 0.9, None, ValueError, r"S, A >= 1.*\(0, 1, 0\)"),
        ([[["a"]]], GOOD_R, 0.9, None, TypeError, "P must be an array of real numbers.*<U1"),
        ([[[1.5, -0.5]], [[0.0, 1.0]]], GOOD_R, 0.9, None, ValueError, r"P\[0, 0, 1\] = -0.5"),
        ([[[1.0, 0.0]], [[0.0, 0.9]]], GOOD_R, 0.9, None, ValueError, r"P\[1, 0, :\] sums to 0.9"),
        ([[[np.nan, 1.0]], [[0.0, 1.0]]], GOOD_R, 0.9, None, ValueError, r"P\[0, 0, 0\] = nan"),
        (GOOD_P, [1.0, 0.0], 0.9, None, ValueError, r"R must have shape \(2, 1\).*\(2,\)"),
        (GOOD_P, [[1.0], [np.inf]], 0.9, None, ValueError, r"R\[1, 0\] = inf, expected a finite"),
        (GOOD_P, [["x"], ["y"]], 0.9, None, TypeError, "R must be an array of real numbers"),
        (GOOD_P, GOOD_R, 1.5, None, ValueError, r"gamma must be in \[0, 1\], received 1.5"),
        (GOOD_P, GOOD_R, -0.1, None, ValueError, r"gamma must be in \[0, 1\], received -0.1"),
        (GOOD_P, GOOD_R, "0.9", None, TypeError, "gamma must be a real number, received '0.9'"),
        (GOOD_P, GOOD_R, True, None, TypeError, "gamma must be a real number, received True"),
        (GOOD_P, GOOD_R, 0.9, [0.5, 0.0], ValueError, "initial sums to 0.5, expected 1"),
        (GOOD_P, GOOD_R, 0.9, [1.0], ValueError, r"initial must have shape \(2,\)"),
        (GOOD_P, GOOD_R, 0.9, [1.5, -0.5], ValueError, r"initial\[1\] = -0.5"),
    ],
)
def test_invalid_input_is_rejected_with_the_offending_entry(
    P: Any, R: Any, gamma: Any, initial: Any, error: type[Exception], match: str
) -> None:
    with pytest.raises(error, match=match):
        TabularMDP(P, R, gamma, initial)


def test_rows_within_tolerance_are_accepted() -> None:
    mdp = TabularMDP([[[1.0 + 1e-10]]], [[0.5]], gamma=0.5)
    assert mdp.n_states == 1 and mdp.n_actions == 1


def test_arrays_are_read_only_copies() -> None:
    P = np.array(GOOD_P)
    mdp = TabularMDP(P, GOOD_R, 0.5)
    P[0, 0, 0] = 0.0
    assert mdp.P[0, 0, 0] == 1.0
    with pytest.raises(ValueError, match="read-only"):
        mdp.P[0, 0, 0] = 0.5


def test_default_initial_is_state_zero() -> None:
    np.testing.assert_array_equal(chain().initial, [1.0, 0.0])


def test_terminal_means_absorbing_with_zero_reward() -> None:
    P = np.zeros((3, 1, 3))
    P[0, 0, 1] = P[1, 0, 1] = P[2, 0, 2] = 1.0
    mdp = TabularMDP(P, [[0.0], [0.0], [1.0]], gamma=0.5)
    # state 1 absorbs with reward 0; state 2 absorbs but pays 1 forever, so it is not terminal
    np.testing.assert_array_equal(mdp.terminal, [False, True, False])


def test_repr_names_sizes_and_terminal_states() -> None:
    assert repr(chain()) == "TabularMDP(n_states=2, n_actions=2, gamma=0.9, terminal=[1])"


# --- exact evaluation ------------------------------------------------------------


def test_evaluate_matches_closed_form() -> None:
    # staying with probability q: V = q * gamma * V + (1 - q) * 1
    q, gamma = 0.25, 0.9
    V = chain(gamma).evaluate([[q, 1 - q], [1.0, 0.0]])
    np.testing.assert_allclose(V, [(1 - q) / (1 - q * gamma), 0.0], rtol=1e-12)


@given(st.data())
def test_evaluate_solves_the_bellman_equation(data: st.DataObject) -> None:
    mdp = data.draw(ANY_MDP)
    pi = data.draw(stochastic_policies(mdp))
    V = mdp.evaluate(pi)
    backup = (pi * mdp.R).sum(axis=1) + mdp.gamma * np.einsum("sa,sat,t->s", pi, mdp.P, V)
    np.testing.assert_allclose(V, backup, atol=1e-8)
    assert np.all(V[mdp.terminal] == 0.0)


def test_evaluate_undiscounted_terminating_policy() -> None:
    # gamma = 1: stay with probability 1/2 until the reward-1 exit, so V(0) = 1
    np.testing.assert_allclose(chain(1.0).evaluate([[0.5, 0.5], [1.0, 0.0]]), [1.0, 0.0])


def test_evaluate_rejects_a_policy_that_never_terminates_with_gamma_one() -> None:
    with pytest.raises(ValueError, match="does not terminate from state 1: with gamma=1"):
        looping(gamma=1.0).evaluate([[1.0]] * 3)


def test_evaluate_rejects_an_mdp_without_terminal_states_with_gamma_one() -> None:
    with pytest.raises(ValueError, match="does not terminate from state 0"):
        TabularMDP([[[1.0]]], [[-1.0]], gamma=1.0).evaluate([[1.0]])


def test_the_same_loop_has_a_value_when_discounted() -> None:
    np.testing.assert_allclose(looping(gamma=0.5).evaluate([[1.0]] * 3), [-1.0, -2.0, 0.0])


@pytest.mark.parametrize(
    ("policy", "error", "match"),
    [
        ([[1.0, 0.0]], ValueError, r"policy must have shape \(2, 2\), received shape \(1, 2\)"),
        ([[0.5, 0.4], [1.0, 0.0]], ValueError, r"policy\[0, :\] sums to 0.9"),
        ([[1.5, -0.5], [1.0, 0.0]], ValueError, r"policy\[0, 1\] = -0.5"),
        ([[np.nan, 1.0], [1.0, 0.0]], ValueError, r"policy\[0, 0\] = nan"),
        ([["a", "b"], ["c", "d"]], TypeError, "policy must be an array of real numbers"),
    ],
)
def test_evaluate_and_q_values_reject_bad_policies(
    policy: Any, error: type[Exception], match: str
) -> None:
    with pytest.raises(error, match=match):
        chain().evaluate(policy)
    with pytest.raises(error, match=match):
        chain().q_values(policy)


@given(st.data())
def test_q_values_are_consistent_with_values(data: st.DataObject) -> None:
    mdp = data.draw(ANY_MDP)
    pi = data.draw(stochastic_policies(mdp))
    V, Q = mdp.evaluate(pi), mdp.q_values(pi)
    assert Q.shape == (mdp.n_states, mdp.n_actions)
    np.testing.assert_allclose((pi * Q).sum(axis=1), V, atol=1e-8)
    np.testing.assert_allclose(Q, mdp.R + mdp.gamma * mdp.P @ V, atol=1e-12)


# --- value iteration and policy iteration ----------------------------------------


@given(st.data())
def test_value_iteration_is_optimal_and_its_greedy_policy_attains_it(data: st.DataObject) -> None:
    mdp = data.draw(ANY_MDP)
    solution = mdp.value_iteration(tol=1e-10)
    assert isinstance(solution, Solution)
    np.testing.assert_allclose(solution.Q.max(axis=1), solution.V, atol=1e-8)
    assert set(np.unique(solution.policy)) <= {0.0, 1.0}
    np.testing.assert_allclose(mdp.evaluate(solution.policy), solution.V, atol=1e-6)
    pi = data.draw(stochastic_policies(mdp))
    assert np.all(mdp.evaluate(pi) <= solution.V + 1e-6)


@given(ANY_MDP)
def test_policy_iteration_matches_value_iteration(mdp: TabularMDP) -> None:
    by_pi, by_vi = mdp.policy_iteration(), mdp.value_iteration(tol=1e-10)
    np.testing.assert_allclose(by_pi.V, by_vi.V, atol=1e-6)
    np.testing.assert_allclose(mdp.evaluate(by_pi.policy), by_pi.V, atol=1e-8)


def test_value_iteration_on_the_chain() -> None:
    solution = chain(0.9).value_iteration()
    np.testing.assert_allclose(solution.V, [1.0, 0.0], atol=1e-10)
    np.testing.assert_array_equal(solution.policy, [[0.0, 1.0], [1.0, 0.0]])


def test_value_iteration_with_gamma_zero_takes_one_sweep() -> None:
    solution = chain(0.0).value_iteration()
    assert solution.iterations == 1
    np.testing.assert_array_equal(solution.V, [1.0, 0.0])


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"tol": 0.0}, ValueError, "tol must be finite and > 0, received 0.0"),
        ({"tol": np.inf}, ValueError, "tol must be finite and > 0, received inf"),
        ({"tol": "1e-6"}, TypeError, "tol must be a real number, received '1e-6'"),
        ({"max_iterations": 0}, ValueError, "max_iterations must be >= 1, received 0"),
        ({"max_iterations": 2.5}, TypeError, "max_iterations must be an integer, received 2.5"),
    ],
)
def test_value_iteration_rejects_bad_settings(
    kwargs: dict[str, Any], error: type[Exception], match: str
) -> None:
    with pytest.raises(error, match=match):
        chain().value_iteration(**kwargs)


def test_value_iteration_reports_non_convergence() -> None:
    with pytest.raises(RuntimeError, match="did not reach tol=1e-10 in 2 sweeps"):
        looping(gamma=0.9).value_iteration(max_iterations=2)


def test_policy_iteration_reports_non_convergence_and_bad_settings() -> None:
    with pytest.raises(RuntimeError, match="policy iteration did not converge in 1 steps"):
        chain(0.9).policy_iteration(max_iterations=1)
    with pytest.raises(ValueError, match="max_iterations must be >= 1, received -1"):
        chain(0.9).policy_iteration(max_iterations=-1)


def test_policy_iteration_needs_a_proper_policy_with_gamma_one() -> None:
    with pytest.raises(ValueError, match="ill-posed: no policy terminates from state 1"):
        looping(gamma=1.0).policy_iteration()


# --- the surrogate view: argument checks (the theorem is in test_theorem.py) ------


def test_surrogate_checks_its_arguments() -> None:
    surrogate = chain().surrogate()
    with pytest.raises(TypeError, match="mdp must be a TabularMDP, received list"):
        SurrogateMDP([1, 2])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"state must be in \[0, 2\), received 2"):
        surrogate.transition(2, [0.5, 0.5])
    with pytest.raises(TypeError, match="state must be an integer, received 0.5"):
        surrogate.reward(0.5, [0.5, 0.5])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"p must have shape \(2,\), received shape \(3,\)"):
        surrogate.reward(0, [0.2, 0.3, 0.5])
    with pytest.raises(ValueError, match="p sums to 1.5, expected 1"):
        surrogate.transition(0, [0.5, 1.0])
    with pytest.raises(ValueError, match=r"mu must have shape \(2, 2\), received shape \(2,\)"):
        surrogate.evaluate([0.5, 0.5])
    with pytest.raises(ValueError, match=r"mu\[1, :\] sums to 2.0"):
        surrogate.task_policy([[0.5, 0.5], [1.0, 1.0]])


def test_optimize_checks_its_arguments() -> None:
    surrogate = chain().surrogate()
    with pytest.raises(ValueError, match=r"start must have shape \(2,\), received shape \(3,\)"):
        surrogate.optimize(start=[1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="start sums to 0.5, expected 1"):
        surrogate.optimize(start=[0.5, 0.0])
    with pytest.raises(ValueError, match="tol must be finite and > 0, received -1.0"):
        surrogate.optimize(tol=-1.0)
    with pytest.raises(TypeError, match="max_iterations must be an integer, received None"):
        surrogate.optimize(max_iterations=None)  # type: ignore[arg-type]


def test_optimize_reports_non_convergence() -> None:
    with pytest.raises(RuntimeError, match="did not reach tol=1e-10 in 1 steps"):
        chain().surrogate().optimize(max_iterations=1)


# --- observation maps ----------------------------------------------------------------


def test_observation_map_validates() -> None:
    np.testing.assert_array_equal(observation_map(None, 3), [0, 1, 2])
    np.testing.assert_array_equal(observation_map(np.array([1, 1, 0], np.uint8), 3), [1, 1, 0])
    with pytest.raises(TypeError, match="observations must be integers, received dtype float64"):
        observation_map([0.0, 1.0], 2)
    with pytest.raises(ValueError, match=r"observations must have shape \(3,\), one per state"):
        observation_map([0, 1], 3)
    with pytest.raises(ValueError, match=r"observations\[1\] = -1, expected an id >= 0"):
        observation_map([0, -1], 2)


def test_aliased_surrogate_shares_rows() -> None:
    surrogate = chain().surrogate(observations=[0, 0])
    assert surrogate.n_observations == 1
    np.testing.assert_array_equal(surrogate.task_policy([[0.3, 0.7]]), [[0.3, 0.7]] * 2)


# --- toy-text envs through from_env -------------------------------------------------


def taxi_id() -> str:
    return "Taxi-v4" if "Taxi-v4" in gym.registry else "Taxi-v3"


def test_frozen_lake_through_from_env() -> None:
    env = gym.make("FrozenLake-v1", is_slippery=True)
    mdp = TabularMDP.from_env(env)
    desc = env.unwrapped.desc.ravel()  # type: ignore[attr-defined]
    np.testing.assert_array_equal(np.flatnonzero(mdp.terminal), np.flatnonzero(desc != b"F")[1:])
    np.testing.assert_array_equal(mdp.initial, desc == b"S")
    # from 14 (left of the goal), "right" slips onto the goal with probability 1/3
    np.testing.assert_allclose(mdp.R[14], [0.0, 1 / 3, 1 / 3, 1 / 3])
    by_vi, by_pi = mdp.value_iteration(tol=1e-12), mdp.policy_iteration()
    np.testing.assert_allclose(by_vi.V, by_pi.V, atol=1e-6)
    # with gamma = 1, V*(start) is the best probability of reaching the goal: 14/17
    assert by_pi.V[0] == pytest.approx(14 / 17, abs=1e-12)


def test_cliff_walking_through_from_env() -> None:
    mdp = TabularMDP.from_env(gym.make("CliffWalking-v1"))
    np.testing.assert_array_equal(np.flatnonzero(mdp.terminal), [47])
    np.testing.assert_array_equal(np.flatnonzero(mdp.initial), [36])
    # the shortest safe path along the cliff edge takes 13 steps
    assert mdp.value_iteration().V[36] == -13.0
    assert mdp.policy_iteration().V[36] == -13.0


def test_taxi_through_from_env() -> None:
    mdp = TabularMDP.from_env(gym.make(taxi_id()), gamma=0.99)
    # the passenger delivered at each of the four stands: taxi there, passenger there
    np.testing.assert_array_equal(np.flatnonzero(mdp.terminal), [0, 85, 410, 475])
    assert mdp.gamma == 0.99 and int((mdp.initial > 0).sum()) == 300
    np.testing.assert_allclose(mdp.value_iteration().V, mdp.policy_iteration().V, atol=1e-6)


class TableEnv(gym.Env[int, int]):
    """A minimal env with a toy-text style table, to exercise from_env's checks."""

    def __init__(self, table: dict[int, Any], n_states: int = 3) -> None:
        self.P = table
        self.initial_state_distrib = np.eye(n_states)[0]
        self.observation_space = gym.spaces.Discrete(n_states)
        self.action_space = gym.spaces.Discrete(1)


def test_from_env_tolerates_clashes_in_unreachable_states() -> None:
    # 0 -> 1 terminates; state 2 cannot be reached but walks into 1 without terminating
    table = {
        0: {0: [(1.0, 1, 1.0, True)]},
        1: {0: [(1.0, 1, 0.0, True)]},
        2: {0: [(1.0, 1, 0.0, False)]},
    }
    mdp = TabularMDP.from_env(TableEnv(table))
    np.testing.assert_array_equal(mdp.terminal, [False, True, False])
    np.testing.assert_array_equal(mdp.evaluate([[1.0]] * 3), [1.0, 0.0, 0.0])


def test_from_env_sums_duplicate_outcomes() -> None:
    table = {0: {0: [(0.5, 1, 2.0, True), (0.5, 1, 4.0, True)]}, 1: {0: [(1.0, 0, 9.0, False)]}}
    mdp = TabularMDP.from_env(TableEnv(table, n_states=2))
    np.testing.assert_array_equal(mdp.P[0, 0], [0.0, 1.0])
    np.testing.assert_array_equal(mdp.R, [[3.0], [0.0]])  # terminal row: absorbing, reward 0


def test_from_env_rejects_inconsistent_termination() -> None:
    table = {
        0: {0: [(0.5, 1, 0.0, True), (0.5, 2, 0.0, False)]},
        1: {0: [(1.0, 1, 0.0, True)]},
        2: {0: [(1.0, 1, 0.0, False)]},
    }
    with pytest.raises(ValueError, match="state 1 is entered with terminated=True and also "):
        TabularMDP.from_env(TableEnv(table))


def test_from_env_rejects_envs_it_cannot_read() -> None:
    with pytest.raises(TypeError, match="from_env needs a toy-text env.*CartPoleEnv lacks them"):
        TabularMDP.from_env(gym.make("CartPole-v1"))
    env = TableEnv({0: {0: [(1.0, 0, 0.0, True)]}}, n_states=1)
    env.observation_space = gym.spaces.Discrete(1, start=1)
    with pytest.raises(TypeError, match=r"observation_space Discrete\(n\) starting at 0"):
        TabularMDP.from_env(env)
    env = TableEnv({0: {0: [(1.0, 0, 0.0, True)]}}, n_states=1)
    env.fickle_passenger = True  # type: ignore[attr-defined]
    with pytest.raises(ValueError, match="fickle_passenger=True changes destinations outside P"):
        TabularMDP.from_env(env)


def test_from_env_rejects_a_bad_start_distribution() -> None:
    env = TableEnv({0: {0: [(1.0, 0, 0.0, True)]}}, n_states=1)
    env.initial_state_distrib = np.array([0.5])
    with pytest.raises(ValueError, match="initial_state_distrib sums to 0.5, expected 1"):
        TabularMDP.from_env(env)


def test_saei_mdp_keeps_its_public_names():
    import saei.mdp

    names = ["FactoredSurrogateMDP", "FloatArray", "IntArray", "PROBABILITY_ATOL", "Solution"]
    names += ["SurrogateMDP", "TabularMDP", "observation_map"]
    assert sorted(saei.mdp.__all__) == sorted(names)
    assert all(hasattr(saei.mdp, name) for name in names)
    assert isinstance(chain().surrogate(), saei.mdp.SurrogateMDP)
