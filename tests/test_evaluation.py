"""saei.evaluation.run_episodes: the evaluation loop shared by saei-eval, SB3 and the benchmarks."""

import gymnasium as gym
import numpy as np
import pytest

from saei.evaluation import Episodes, run_episodes
from tests.helpers import SpaceEnv


def test_episode_k_starts_from_reset_seed_plus_k():
    env = gym.make("CartPole-v1")
    together = run_episodes(env, lambda obs, info: 1, n_episodes=3, seed=7)
    alone = [run_episodes(env, lambda obs, info: 1, n_episodes=1, seed=7 + k) for k in range(3)]
    assert together.returns == [e.returns[0] for e in alone]
    assert together.lengths == [e.lengths[0] for e in alone]
    first = []
    run_episodes(env, lambda obs, info: first.append(obs) or 1, n_episodes=1, seed=8)
    np.testing.assert_array_equal(first[0], env.reset(seed=8)[0])


def test_returns_and_lengths_are_summed_per_episode():
    env = SpaceEnv(gym.spaces.Box(0.0, 5.0, (1,)))  # reward = action, 10 steps an episode
    action = np.array([2.0], np.float32)
    episodes = run_episodes(env, lambda obs, info: action, n_episodes=2, seed=0)
    assert episodes == Episodes(returns=[20.0, 20.0], lengths=[10, 10], cut=0)


def test_the_policy_sees_the_info_that_came_with_each_observation():
    masks = [np.array([1, 0, 0], np.int8), np.array([0, 0, 1], np.int8)]
    env = SpaceEnv(gym.spaces.Discrete(3), masks=masks)
    run_episodes(env, lambda obs, info: int(np.argmax(info["action_mask"])), 1, seed=0)
    # reset gives mask 0, step t gives mask t % 2: the actions alternate 0, 2, 0, ...
    assert env.actions == [0, 2] * 5


def test_max_steps_cuts_episodes_and_counts_them():
    env = SpaceEnv(gym.spaces.Discrete(2))
    assert run_episodes(env, lambda obs, info: 1, 3, seed=0, max_steps=4) == Episodes(
        [4.0] * 3, [4] * 3, 3
    )


def test_an_episode_the_env_ends_at_max_steps_is_not_cut():
    env = SpaceEnv(gym.spaces.Discrete(2))  # truncates itself at step 10
    assert run_episodes(env, lambda obs, info: 1, 2, seed=0, max_steps=10).cut == 0
    assert run_episodes(env, lambda obs, info: 1, 2, seed=0, max_steps=11).cut == 0


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"n_episodes": 0}, ValueError, "n_episodes must be an int >= 1, received 0"),
        ({"n_episodes": 1.5}, TypeError, "n_episodes must be an int, received 1.5"),
        ({"n_episodes": True}, TypeError, "n_episodes must be an int, received True"),
        ({"seed": -1}, ValueError, "seed must be an int >= 0, received -1"),
        ({"seed": None}, TypeError, "seed must be an int, received None"),
        ({"max_steps": 0}, ValueError, "max_steps must be an int >= 1, received 0"),
        ({"max_steps": "5"}, TypeError, "max_steps must be an int, received '5'"),
    ],
)
def test_bad_arguments_are_refused_before_the_env_is_touched(kwargs, error, message):
    env = SpaceEnv(gym.spaces.Discrete(2))
    arguments = {"n_episodes": 1, "seed": 0, **kwargs}
    with pytest.raises(error, match=f"^{message}$"):
        run_episodes(env, lambda obs, info: 1, **arguments)
    assert env.actions == []
