"""ShortCorridor (Sutton & Barto, Example 13.1): exact values, the aliased optimum, the env."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import load_env_creator
from gymnasium.utils.env_checker import check_env

import saei  # noqa: F401  (registers saei/ShortCorridor-v0)
from saei import SurrogateProbabilityEnv
from saei.envs import ShortCorridorEnv, short_corridor_mdp, short_corridor_value
from saei.envs.short_corridor import LEFT, OPTIMAL_P_RIGHT, OPTIMAL_VALUE, RIGHT


def memoryless(p_right: float) -> np.ndarray:
    """The task policy that picks right with probability p in every (aliased) state."""
    return np.tile([1.0 - p_right, p_right], (4, 1))


@pytest.mark.parametrize("p", [0.01, 0.1, 0.3, 0.5, OPTIMAL_P_RIGHT, 0.7, 0.9, 0.99])
def test_evaluate_reproduces_the_closed_form(p: float) -> None:
    closed_form = (2 * p - 4) / (p * (1 - p))
    assert short_corridor_mdp().evaluate(memoryless(p))[0] == pytest.approx(closed_form, rel=1e-12)
    assert short_corridor_value(p) == pytest.approx(closed_form, rel=1e-15)


def test_optimum_and_epsilon_greedy_values() -> None:
    mdp = short_corridor_mdp()
    assert OPTIMAL_P_RIGHT == pytest.approx(0.5858, abs=1e-4)
    assert OPTIMAL_VALUE == pytest.approx(-11.657, abs=1e-3)
    assert mdp.evaluate(memoryless(OPTIMAL_P_RIGHT))[0] == pytest.approx(OPTIMAL_VALUE, rel=1e-12)
    grid = np.linspace(0.001, 0.999, 999)
    assert max(short_corridor_value(float(p)) for p in grid) <= OPTIMAL_VALUE
    # epsilon-greedy (epsilon = 0.1) around "right" and around "left"
    assert round(float(mdp.evaluate(memoryless(0.95))[0]), 1) == -44.2
    assert round(float(mdp.evaluate(memoryless(0.05))[0]), 1) == -82.1


def test_surrogate_optimum_under_aliasing_is_stochastic() -> None:
    mdp = short_corridor_mdp()
    solution = mdp.surrogate(observations=[0, 0, 0, 0]).optimize(start=mdp.initial)
    assert solution.policy.shape == (1, 2)
    assert solution.policy[0, RIGHT] == pytest.approx(OPTIMAL_P_RIGHT, abs=1e-6)
    assert solution.V[0] == pytest.approx(OPTIMAL_VALUE, abs=1e-9)


def test_fully_observed_optimum_is_deterministic_and_better() -> None:
    mdp = short_corridor_mdp()
    solution = mdp.surrogate().optimize()
    # right, left (switched), right: the goal in three steps
    np.testing.assert_allclose(solution.policy[:3], [[0, 1], [1, 0], [0, 1]], atol=1e-9)
    np.testing.assert_allclose(solution.V, [-3.0, -2.0, -1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(mdp.value_iteration().V, solution.V, atol=1e-9)


@pytest.mark.parametrize("p", [0.0, 1.0])
def test_deterministic_memoryless_policies_never_arrive(p: float) -> None:
    assert short_corridor_value(p) == -math.inf
    with pytest.raises(ValueError, match="does not terminate from state 0"):
        short_corridor_mdp().evaluate(memoryless(p))


@pytest.mark.parametrize(
    ("p", "error", "match"),
    [
        (-0.1, ValueError, r"p_right must be a probability in \[0, 1\], received -0.1"),
        (1.5, ValueError, r"p_right must be a probability in \[0, 1\], received 1.5"),
        (math.nan, ValueError, r"p_right must be a probability in \[0, 1\], received nan"),
        ("0.5", TypeError, "p_right must be a real number, received '0.5'"),
        (True, TypeError, "p_right must be a real number, received True"),
    ],
)
def test_short_corridor_value_rejects_bad_input(
    p: object, error: type[Exception], match: str
) -> None:
    with pytest.raises(error, match=match):
        short_corridor_value(p)  # type: ignore[arg-type]


def test_env_dynamics_switch_actions_in_the_middle_state() -> None:
    env = ShortCorridorEnv()
    assert env.observation_space == gym.spaces.Discrete(1)
    assert env.action_space == gym.spaces.Discrete(2)
    assert env.reset(seed=0) == (0, {"state": 0})
    assert env.step(np.int64(LEFT)) == (0, -1.0, False, False, {"state": 0})
    assert env.step(np.int64(RIGHT)) == (0, -1.0, False, False, {"state": 1})
    assert env.step(np.int64(RIGHT)) == (0, -1.0, False, False, {"state": 0})
    env.step(np.int64(RIGHT))
    assert env.step(np.int64(LEFT)) == (0, -1.0, False, False, {"state": 2})
    assert env.step(np.int64(RIGHT)) == (0, -1.0, True, False, {"state": 3})


def test_env_passes_check_env_and_truncates() -> None:
    check_env(ShortCorridorEnv(), skip_render_check=True)
    env = ShortCorridorEnv(max_episode_steps=3)
    env.reset(seed=0)
    assert [env.step(np.int64(LEFT))[3] for _ in range(3)] == [False, False, True]


def test_registered_id_and_entry_point_build_the_env() -> None:
    creator = load_env_creator("saei.envs.short_corridor:ShortCorridorEnv")
    assert isinstance(creator(), ShortCorridorEnv)
    assert isinstance(gym.make("saei/ShortCorridor-v0").unwrapped, ShortCorridorEnv)


def test_monte_carlo_return_of_the_optimal_probability_matches_the_value() -> None:
    env = SurrogateProbabilityEnv(ShortCorridorEnv())
    p, episodes = np.array([1.0 - OPTIMAL_P_RIGHT, OPTIMAL_P_RIGHT]), 3000
    returns = np.zeros(episodes)
    env.reset(seed=0)
    for episode in range(episodes):
        env.reset()
        done = False
        while not done:
            _, reward, terminated, truncated, _ = env.step(p)
            returns[episode] += float(reward)
            done = terminated or truncated
    # truncation at 1000 steps has probability < 1e-40 here, so returns are unbiased; the mean of
    # n i.i.d. returns has standard error sd / sqrt(n): a 4.5-standard-error band is left with
    # probability < 1e-5 (CLT).
    assert abs(returns.mean() - OPTIMAL_VALUE) < 4.5 * returns.std(ddof=1) / np.sqrt(episodes)
