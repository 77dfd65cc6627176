"""TabularEnv: a seeded Gymnasium simulator of any TabularMDP."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given
from scipy import stats

from saei.envs import TabularEnv
from saei.mdp import TabularMDP
from saei.testing import mdps


def corridor() -> TabularMDP:
    """0 -> 1 -> 2 (terminal) under action 1; action 0 stays. Reward = state + 1."""
    P = np.zeros((3, 2, 3))
    P[[0, 1], 0, [0, 1]] = 1.0
    P[[0, 1], 1, [1, 2]] = 1.0
    P[2, :, 2] = 1.0
    R = [[1.0, 1.0], [2.0, 2.0], [0.0, 0.0]]
    return TabularMDP(P, R, gamma=1.0, initial=[0.5, 0.5, 0.0])


def trajectory(env: TabularEnv, seed: int, steps: int = 30) -> list[int]:
    env.reset(seed=seed)
    states = []
    for t in range(steps):
        _, _, terminated, truncated, info = env.step(np.int64(t % env.mdp.n_actions))
        states.append(info["state"])
        if terminated or truncated:
            states.append(env.reset()[1]["state"])
    return states


@given(mdps(max_states=4))
def test_check_env_passes_for_any_mdp(mdp: TabularMDP) -> None:
    check_env(TabularEnv(mdp, max_episode_steps=5), skip_render_check=True)


def test_spaces_follow_the_mdp() -> None:
    env = TabularEnv(corridor())
    assert env.observation_space == gym.spaces.Discrete(3)
    assert env.action_space == gym.spaces.Discrete(2)


def test_reset_seed_reproduces_the_trajectory() -> None:
    mdp = TabularMDP(np.full((3, 2, 3), 1 / 3), np.zeros((3, 2)), 0.9, [1 / 3] * 3)
    env, other = TabularEnv(mdp), TabularEnv(mdp)
    assert trajectory(env, seed=5) == trajectory(other, seed=5)
    assert trajectory(env, seed=5) != trajectory(env, seed=6)


def test_step_pays_the_expected_reward_and_terminates_on_entering_a_terminal_state() -> None:
    env = TabularEnv(corridor())
    obs, info = env.reset(seed=0, options={"state": 1})
    assert obs == 1 and info == {"state": 1}
    assert env.step(np.int64(0)) == (1, 2.0, False, False, {"state": 1})
    assert env.step(np.int64(1)) == (2, 2.0, True, False, {"state": 2})


def test_truncates_after_max_episode_steps_unless_terminated() -> None:
    env = TabularEnv(corridor(), max_episode_steps=2)
    env.reset(options={"state": 0})
    assert env.step(np.int64(0))[2:4] == (False, False)
    assert env.step(np.int64(0))[2:4] == (False, True)
    env.reset(options={"state": 0})
    env.step(np.int64(1))
    assert env.step(np.int64(1))[2:4] == (True, False)


def test_reset_draws_the_start_state_from_initial() -> None:
    mdp = corridor()
    env, n = TabularEnv(mdp), 4000
    env.reset(seed=0)
    counts = np.bincount([env.reset()[1]["state"] for _ in range(n)], minlength=3)
    assert counts[2] == 0
    # chi-square goodness of fit over the two possible start states (expected 2000 each)
    assert stats.chisquare(counts[:2], n * mdp.initial[:2]).pvalue > 1e-3


def test_next_states_follow_P() -> None:
    mdp = TabularMDP(np.array([[[0.1, 0.6, 0.3]]] * 3), np.zeros((3, 1)), 0.9)
    env, n = TabularEnv(mdp), 10_000
    env.reset(seed=0)
    counts = np.bincount([env.step(np.int64(0))[4]["state"] for _ in range(n)], minlength=3)
    # chi-square goodness of fit, df = 2, every expected count >= 1000
    assert stats.chisquare(counts, n * mdp.P[0, 0]).pvalue > 1e-3


def test_observations_alias_states_and_info_keeps_the_state() -> None:
    env = TabularEnv(corridor(), observations=[0, 0, 1])
    assert env.observation_space == gym.spaces.Discrete(2)
    obs, info = env.reset(options={"state": 1})
    assert (obs, info["state"]) == (0, 1)
    assert env.step(np.int64(1))[0] == 1


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"mdp": "FrozenLake-v1"}, TypeError, "mdp must be a TabularMDP, received str"),
        ({"max_episode_steps": 0}, ValueError, "max_episode_steps must be >= 1, received 0"),
        ({"max_episode_steps": 2.0}, TypeError, "must be an int or None, received 2.0"),
        ({"observations": [0, 1]}, ValueError, r"observations must have shape \(3,\)"),
    ],
)
def test_constructor_rejects_bad_arguments(
    kwargs: dict[str, Any], error: type[Exception], match: str
) -> None:
    with pytest.raises(error, match=match):
        TabularEnv(**{"mdp": corridor(), **kwargs})


def test_reset_rejects_bad_options() -> None:
    env = TabularEnv(corridor())
    with pytest.raises(ValueError, match=r"unknown reset options \['start'\], expected only"):
        env.reset(options={"start": 0})
    for state in (3, -1, 1.0, True):
        with pytest.raises(ValueError, match=r"options\['state'\] must be an int in \[0, 3\)"):
            env.reset(options={"state": state})


def test_step_rejects_bad_actions_and_a_missing_reset() -> None:
    env = TabularEnv(corridor())
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        env.step(np.int64(0))
    env.reset()
    with pytest.raises(ValueError, match=r"action must be in Discrete\(2\), received 2"):
        env.step(2)  # type: ignore[arg-type]
