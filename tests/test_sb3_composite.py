"""Stable-Baselines3 on composite action spaces: the one-hot buffer and TD3 learning.

The learning tests (``slow``) train TD3 with one torch thread: 64x64 networks,
batch 128, one gradient step per env step, Gaussian action noise 0.1, 500
warm-up steps, ``gamma=0`` (both tasks are contextual bandits: the contexts do
not depend on the actions, so every discount has the same optimal policy) and
the logit surrogate with ``bound=3`` (on the probability surrogate TD3's tanh
actor saturated on a wrong choice or bit at some seeds). The score is the
greedy return on the raw task over 50 episodes (seeded 0-49) divided by the
optimum on the same contexts; each test asks 2 of seeds 0, 1, 2 to score 0.9
within the budget, scored every 2k steps (``tests.learning``). At seed 0 TD3
never takes the hybrid's flat target (best for ``|x| < 1/4``, about 6% of the
optimum) and stays at 0.92-0.93; with the one-hot buffer at learning rate 1e-3
a seed stayed at 0.67, so the test keeps SB3's own buffer.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.noise import NormalActionNoise

import saei
from saei.composite import CompositeLayout
from saei.envs.parameterised import optimal_action
from saei.integrations.sb3 import OneHotReplayBuffer, evaluate_on_task, scaled_corners
from saei.integrations.sb3_presets import continuous_preset
from tests.helpers import SpaceEnv
from tests.learning import learn_until, seeds_that_learn

torch.set_num_threads(1)

NESTED = gym.spaces.Dict(
    {
        "jump": gym.spaces.Discrete(2),
        "buttons": gym.spaces.MultiBinary(3),
        "aim": gym.spaces.Box(-1, 1),
    }
)


class SignsEnv(gym.Env[np.ndarray, np.ndarray]):
    """A ``MultiBinary(4)`` task: press button ``j`` exactly when ``x_j > 0``.

    Each step shows ``x ~ U[-1, 1]^4`` and pays the fraction of buttons set
    right; episodes are truncated after 10 steps, so the optimal return is 10
    and a random policy earns 5.
    """

    observation_space = gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
    action_space = gym.spaces.MultiBinary(4)

    def __init__(self) -> None:
        self.x = np.zeros(4, np.float32)
        self.t = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.t = 0
        self.x = self.np_random.uniform(-1.0, 1.0, 4).astype(np.float32)
        return self.x, {}

    def step(self, action: np.ndarray):
        assert self.action_space.contains(action)
        reward = float(np.mean(action == (self.x > 0)))
        self.t += 1
        self.x = self.np_random.uniform(-1.0, 1.0, 4).astype(np.float32)
        return self.x, reward, False, self.t >= 10, {}


def test_the_buffer_relabels_every_discrete_leaf_and_keeps_the_box_as_taken():
    env = saei.SurrogateProbabilityEnv(SpaceEnv(NESTED))
    model = TD3(
        "MlpPolicy",
        env,
        replay_buffer_class=OneHotReplayBuffer,
        replay_buffer_kwargs={"task_action_space": NESTED},
        learning_starts=30,
        policy_kwargs={"net_arch": [8]},
        seed=0,
    )
    model.learn(60)
    stored = model.replay_buffer.actions[:60, 0]
    task_actions = env.env.actions[:60]
    layout = env.layout  # aim 0, buttons 1:4, jump 4:6
    for row, task_action in zip(stored, task_actions, strict=True):
        np.testing.assert_array_equal(row[1:4], 2.0 * task_action["buttons"] - 1.0)
        np.testing.assert_array_equal(row[4:6], 2.0 * np.eye(2)[task_action["jump"]] - 1.0)
        # the Box entry is the agent's scaled action, which the env clipped to [-1, 1]
        assert row[0] == pytest.approx(float(task_action["aim"][0]), abs=1e-6)
    assert layout.discrete_entries.tolist() == [False] + [True] * 5


def test_interpolated_critic_inputs_mix_only_the_discrete_entries():
    obs_space = gym.spaces.Box(0, 1, (1,))
    box = saei.SurrogateProbabilityEnv(SpaceEnv(NESTED)).action_space  # aim, buttons, jump
    buffer = OneHotReplayBuffer(
        8,
        obs_space,
        box,
        device="cpu",
        n_envs=2,
        task_action_space=NESTED,
        store="interpolated",
        icl_seed=0,
    )
    agent = np.array([[0.3, 0.2, -0.4, 0.9, -0.1, 0.5], [-0.7, -0.9, 0.8, 0.1, 0.6, -0.2]])
    infos = [
        {
            "task_action": {
                "aim": np.array([aim], np.float32),
                "buttons": np.array(buttons, np.int8),
                "jump": jump,
            }
        }
        for aim, buttons, jump in ((0.3, [1, 0, 1], 1), (-0.7, [0, 0, 1], 0))
    ]
    for _ in range(3):
        buffer.add(np.zeros((2, 1)), np.zeros((2, 1)), agent, np.zeros(2), np.zeros(2), infos)
    corners = buffer.actions[0]
    np.testing.assert_array_equal(corners[:, 0], agent[:, 0].astype(np.float32))
    np.testing.assert_array_equal(corners[:, 1:], [[1, -1, 1, -1, 1], [-1, -1, 1, 1, -1]])
    x = buffer.sample(64).actions.numpy()
    from_env = [int(np.flatnonzero(corners[:, 0] == row[0])[0]) for row in x]
    u, c = agent[from_env].astype(np.float32), corners[from_env]
    # Box entries: exactly the action as taken; discrete entries: one w per row on [U, corner]
    np.testing.assert_array_equal(x[:, 0], u[:, 0])
    w = (x[:, 1:] - c[:, 1:]) / (u[:, 1:] - c[:, 1:])
    np.testing.assert_allclose(w, np.repeat(w[:, :1], 5, axis=1), atol=1e-5)
    assert ((w >= 0) & (w <= 1)).all() and np.ptp(w[:, 0]) > 0.5


def test_composite_buffers_need_the_task_space_and_check_its_actions():
    layout = CompositeLayout.from_space(NESTED)
    with pytest.raises(ValueError, match=r"task action \{'jump': 2\} is not an action of Dict"):
        scaled_corners([{"jump": 2}], layout, np.zeros((1, 6)))
    obs_space = gym.spaces.Box(0, 1, (1,))
    box = gym.spaces.Box(0, 1, (6,))
    with pytest.raises(ValueError, match="has 7 surrogate entries, but the agent's action space"):
        OneHotReplayBuffer(4, obs_space, box, task_action_space=gym.spaces.MultiBinary(7))
    buffer = OneHotReplayBuffer(4, obs_space, box, device="cpu")  # Discrete(6) by default
    with pytest.raises(ValueError, match="is not an action of Discrete.*task_action_space"):
        buffer.add(
            np.zeros((1, 1)),
            np.zeros((1, 1)),
            np.zeros((1, 6)),
            np.zeros(1),
            np.zeros(1),
            [{"task_action": (1, np.zeros(1))}],
        )


def td3(env: gym.Env, learning_rate: float, seed: int) -> TD3:
    """TD3 with the shared preset's networks and batch, one gradient step per env step."""
    size = env.action_space.shape[0]
    kwargs = continuous_preset(
        learning_rate=learning_rate,
        gamma=0.0,
        learning_starts=500,
        train_freq=1,
        gradient_steps=1,
        action_noise=NormalActionNoise(np.zeros(size), np.full(size, 0.1)),
        seed=seed,
    )
    return TD3("MlpPolicy", env, **kwargs)


EPISODES = 50


def optimal_returns(episodes: int) -> list[float]:
    """Returns of the optimal policy on episodes seeded 0, 1, ... (as ``evaluate_on_task``)."""
    env = gym.make("saei/ParameterisedTarget-v0")
    returns = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=episode)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(optimal_action(float(obs[0])))
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return returns


def hybrid_run(seed: int) -> tuple[TD3, Callable[[BaseAlgorithm], float]]:
    """TD3 on the parameterised-action env; score: greedy return / optimum on the same contexts."""
    env = saei.make("saei/ParameterisedTarget-v0", surrogate="logit", bound=3.0)
    task = gym.make("saei/ParameterisedTarget-v0")
    optimum = np.mean(optimal_returns(EPISODES))  # contexts of seeds 0 .. 49: 5.388

    def score(model: BaseAlgorithm) -> float:
        return np.mean(evaluate_on_task(model, task, n_episodes=EPISODES, env=env)) / optimum

    return td3(env, 3e-4, seed), score


def bits_run(seed: int) -> tuple[TD3, Callable[[BaseAlgorithm], float]]:
    """TD3 on :class:`SignsEnv`; score: greedy return / the optimum 10."""
    env = saei.SurrogateLogitEnv(SignsEnv(), bound=3.0)
    task = SignsEnv()

    def score(model: BaseAlgorithm) -> float:
        return np.mean(evaluate_on_task(model, task, n_episodes=EPISODES, env=env)) / 10

    return td3(env, 1e-3, seed), score


#: Env steps each seed may train; scored every 2k steps.
BUDGET = 8_000


def reaches_90_percent(run: Callable[[int], tuple[TD3, Callable[[BaseAlgorithm], float]]]):
    """``learns(seed)`` for :func:`seeds_that_learn`: 90% of the optimum within ``BUDGET``."""

    def learns(seed: int) -> bool:
        model, score = run(seed)
        scores = learn_until(model, BUDGET, 2_000, score, target=0.9)
        print(f"{run.__name__}, seed {seed}: greedy return / optimum {scores}")
        return scores[-1][1] >= 0.9

    return learns


@pytest.mark.slow
@pytest.mark.learning
def test_td3_learns_the_parameterised_action_env_to_within_10_percent_of_its_optimum():
    """2 of seeds 0, 1, 2 reach 90% of the optimum within 8k steps.

    Seeds 0-4 traced to 12k: 0.9 first at 4k, 2k, 8k, 2k, 4k here (under
    ``ATEN_CPU_CAPABILITY=default``: 4k, 2k, 6k, 2k, 4k); at 12k 0.93, 0.98,
    0.93, 0.99, 0.99 (0.93, 0.98, 0.98, 0.98, 0.98).
    """
    assert len(seeds_that_learn(reaches_90_percent(hybrid_run), [0, 1, 2], k=2)) == 2


@pytest.mark.slow
@pytest.mark.learning
def test_td3_learns_a_multibinary_task_to_within_10_percent_of_its_optimum():
    """2 of seeds 0, 1, 2 reach 90% of the optimum within 8k steps.

    Seeds 0-4 traced to 12k: 0.9 first at 4k, 2k, 4k, 2k, 2k here, the same
    under ``ATEN_CPU_CAPABILITY=default``; from 6k on 0.95-0.98 at every seed.
    """
    assert len(seeds_that_learn(reaches_90_percent(bits_run), [0, 1, 2], k=2)) == 2
