"""The equivalence theorem: exactly on generated MDPs, then through the env interface.

1. V_pi equals the surrogate value of mu = pi, and Q~(s, p) = sum_a p_a Q(s, a).
2. The surrogate optimum (found over the simplex) is the task optimum V*, and
   phi . mu* is an optimal task policy.
3. The product: SurrogateProbabilityEnv(TabularEnv(mdp)) samples next states
   from sum_a p_a P[s, a] and its Monte-Carlo returns match evaluate.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy import stats

from saei import SurrogateProbabilityEnv
from saei.envs import TabularEnv
from saei.mdp import FloatArray, TabularMDP
from saei.testing import mdps, stochastic_policies

ANY_MDP = st.one_of(mdps(), mdps(terminating=True))
# Chi-square tests below reject at this level; with a fixed seed each is deterministic.
ALPHA = 1e-3


@given(st.data())
def test_task_value_equals_surrogate_value(data: st.DataObject) -> None:
    mdp = data.draw(ANY_MDP)
    pi = data.draw(stochastic_policies(mdp))
    np.testing.assert_allclose(mdp.surrogate().evaluate(pi), mdp.evaluate(pi), rtol=0, atol=1e-8)


@given(st.data())
def test_surrogate_q_is_linear_in_p(data: st.DataObject) -> None:
    mdp = data.draw(ANY_MDP)
    mu = data.draw(stochastic_policies(mdp))
    state = data.draw(st.integers(0, mdp.n_states - 1))
    p = data.draw(stochastic_policies(mdp))[0]
    q = mdp.surrogate().q_value(state, p, mu)
    assert q == pytest.approx(float(p @ mdp.q_values(mu)[state]), rel=0, abs=1e-8)


@given(ANY_MDP)
def test_surrogate_optimum_is_the_task_optimum(mdp: TabularMDP) -> None:
    optimum = mdp.value_iteration(tol=1e-10).V
    surrogate = mdp.surrogate()
    solution = surrogate.optimize()
    np.testing.assert_allclose(solution.V, optimum, rtol=0, atol=1e-6)
    np.testing.assert_allclose(solution.Q.max(axis=1), optimum, rtol=0, atol=1e-6)
    # phi . mu*, run on the task MDP, is optimal there
    task_policy = surrogate.task_policy(solution.policy)
    np.testing.assert_allclose(mdp.evaluate(task_policy), optimum, rtol=0, atol=1e-6)


# --- 3. the product: the wrapper around the simulator ----------------------------


def product_mdp() -> TabularMDP:
    """A fixed random MDP: 4 states (state 3 terminal), 3 actions, gamma = 0.5."""
    rng = np.random.default_rng(2024)
    P = rng.dirichlet(np.ones(4), size=(4, 3))
    P[3] = np.eye(4)[3]
    R = rng.uniform(-1.0, 1.0, size=(4, 3))
    R[3] = 0.0
    return TabularMDP(P, R, gamma=0.5, initial=[0.5, 0.5, 0.0, 0.0])


def test_wrapper_samples_next_states_from_the_surrogate_transition() -> None:
    mdp = product_mdp()
    env = SurrogateProbabilityEnv(TabularEnv(mdp))
    state, p, n = 1, np.array([0.2, 0.5, 0.3]), 20_000
    next_states, actions = np.zeros(4), np.zeros(3)
    env.reset(seed=0)
    for _ in range(n):
        env.reset(options={"state": state})
        _, _, _, _, info = env.step(p)
        next_states[info["state"]] += 1
        actions[info["task_action"]] += 1
    np.testing.assert_allclose(info["action_probs"], p, rtol=0, atol=1e-7)
    expected = n * mdp.surrogate().transition(state, p)
    # chi-square goodness of fit (df = cells - 1; every expected count > 500)
    assert stats.chisquare(next_states, expected).pvalue > ALPHA
    assert stats.chisquare(actions, n * p).pvalue > ALPHA


def monte_carlo_returns(
    env: SurrogateProbabilityEnv[np.int64], mu: FloatArray, gamma: float, episodes: int
) -> FloatArray:
    """Discounted returns of episodes in which the agent emits mu[observation]."""
    returns = np.zeros(episodes)
    env.reset(seed=1)
    for episode in range(episodes):
        obs, _ = env.reset()
        done, discount = False, 1.0
        while not done:
            obs, reward, terminated, truncated, _ = env.step(mu[obs])
            returns[episode] += discount * float(reward)
            discount *= gamma
            done = terminated or truncated
    return returns


def test_monte_carlo_returns_of_a_surrogate_policy_match_evaluate() -> None:
    mdp = product_mdp()
    mu = np.array([[0.6, 0.3, 0.1], [0.1, 0.1, 0.8], [1 / 3, 1 / 3, 1 / 3], [1.0, 0.0, 0.0]])
    horizon, episodes = 40, 4000
    env = SurrogateProbabilityEnv(TabularEnv(mdp, max_episode_steps=horizon))
    returns = monte_carlo_returns(env, mu, mdp.gamma, episodes)
    exact = float(mdp.initial @ mdp.surrogate().evaluate(mu))
    # truncation at the horizon biases a return by at most gamma^H max|R| / (1 - gamma) (< 1e-11);
    # the mean of n i.i.d. returns has standard error sd / sqrt(n): a 4.5-standard-error band
    # is left with probability < 1e-5 (CLT).
    bias = mdp.gamma**horizon * np.abs(mdp.R).max() / (1.0 - mdp.gamma)
    bound = 4.5 * returns.std(ddof=1) / np.sqrt(episodes) + bias
    assert abs(returns.mean() - exact) < bound


@pytest.mark.parametrize("gamma", [1.0, 0.9])
def test_frozen_lake_surrogate_optimum_matches_value_and_policy_iteration(gamma: float) -> None:
    mdp = TabularMDP.from_env(gym.make("FrozenLake-v1", is_slippery=True), gamma=gamma)
    by_vi, by_pi = mdp.value_iteration(tol=1e-12), mdp.policy_iteration()
    solution = mdp.surrogate().optimize()
    np.testing.assert_allclose(by_vi.V, by_pi.V, rtol=0, atol=1e-6)
    np.testing.assert_allclose(solution.V, by_pi.V, rtol=0, atol=1e-6)
    np.testing.assert_allclose(solution.V, by_vi.V, rtol=0, atol=1e-6)
