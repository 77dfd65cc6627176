"""Stable-Baselines3's TD3 and SAC, unchanged, learn discrete tasks through the wrapper.

Settings: ``saei.integrations.sb3_presets.CONTINUOUS`` (64x64 networks, batch
128, buffer 100k, 4 gradient steps every 4 env steps, learning rate 1e-3, SB3's
defaults otherwise; TD3 without action noise: the env's sampling explores),
with the warm-up below, one torch thread. Each test asks k of n seeds to reach
its target within a budget, scored during training (``tests.learning``); the
margins in each docstring were measured here (AMD EPYC, AVX2) under the
machine's own ``ATEN_CPU_CAPABILITY`` and under ``ATEN_CPU_CAPABILITY=default``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm

import saei
from saei.integrations.sb3 import evaluate_on_task
from saei.integrations.sb3_presets import continuous_preset
from tests.learning import learn_until, seeds_that_learn

pytestmark = [pytest.mark.slow, pytest.mark.learning]


class ArmBandit(gym.Env[np.ndarray, int]):
    """A contextual bandit: the observation names one of 4 arms; pulling it pays 1.

    One step per episode; the arm is drawn from the env's own generator.
    """

    observation_space = gym.spaces.Box(0.0, 1.0, (4,), np.float32)
    action_space = gym.spaces.Discrete(4)

    def __init__(self) -> None:
        self.arm = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.arm = int(self.np_random.integers(4))
        return np.eye(4, dtype=np.float32)[self.arm], {}

    def step(self, action: int):
        reward = float(action == self.arm)
        return np.eye(4, dtype=np.float32)[self.arm], reward, True, False, {}


#: Per algorithm: surrogate normalisation and warm-up (uniform random actions)
#: steps. TD3 on the bandit needs the "project" normalisation and a longer
#: warm-up: with "sum" its deterministic actor saturates on a wrong arm.
BANDIT = {TD3: ("project", 1000), SAC: ("sum", 100)}


def new_model(algo: type[BaseAlgorithm], env: gym.Env, seed: int, warmup: int) -> BaseAlgorithm:
    torch.set_num_threads(1)
    return algo("MlpPolicy", env, **continuous_preset(seed=seed, learning_starts=warmup))


def greedy_returns(model: BaseAlgorithm, env: gym.Env, episodes: int) -> list[float]:
    """Returns on a surrogate env with ``sampling="greedy"``; episode k is seeded k."""
    returns = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=episode)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(
                model.predict(obs, deterministic=True)[0]
            )
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return returns


def bandit_run(
    algo: type[BaseAlgorithm], seed: int
) -> tuple[BaseAlgorithm, Callable[[BaseAlgorithm], float]]:
    """A fresh bandit model and its score: greedy accuracy over 200 episodes."""
    normalization, warmup = BANDIT[algo]
    env = saei.SurrogateProbabilityEnv(ArmBandit(), normalization=normalization)
    greedy = saei.SurrogateProbabilityEnv(
        ArmBandit(), normalization=normalization, sampling="greedy"
    )

    def score(model: BaseAlgorithm) -> float:
        return float(np.mean(greedy_returns(model, greedy, 200)))

    return new_model(algo, env, seed, warmup), score


def cartpole_run(
    algo: type[BaseAlgorithm], seed: int
) -> tuple[BaseAlgorithm, Callable[[BaseAlgorithm], float]]:
    """A fresh CartPole model and its score: mean greedy return over 10 episodes.

    The wrapper's default ("sum") normalisation, the preset's 100 warm-up steps.
    """
    greedy = saei.make("CartPole-v1", sampling="greedy")

    def score(model: BaseAlgorithm) -> float:
        return float(np.mean(greedy_returns(model, greedy, 10)))

    return new_model(algo, saei.make("CartPole-v1"), seed, 100), score


@pytest.mark.parametrize("algo", [TD3, SAC], ids=["TD3", "SAC"])
def test_learns_a_contextual_bandit_mapping_states_to_different_actions(algo):
    """2 of seeds 0, 1, 2 reach greedy accuracy 0.95 within the budget, each arm pulled right.

    Scored every 500 steps, seeds 0-4 traced to 6k; accuracy 1.0 first at
    these steps, the same under ``ATEN_CPU_CAPABILITY=default``: TD3 (1000
    warm-up steps) 1.5k, 1.5k, 1.5k, 1.5k, 2k, then 1.0 at every score but one
    (seed 4, default: 0.8 at 2.5k), budget 3k; SAC 500 (its first score) for
    every seed, then 1.0 at every score, budget 2k.
    """
    budget = {TD3: 3_000, SAC: 2_000}[algo]

    def learns(seed: int) -> bool:
        model, score = bandit_run(algo, seed)
        scores = learn_until(model, budget, 500, score, target=0.95)
        print(f"{algo.__name__} bandit, seed {seed}: greedy accuracy {scores}")
        chosen = {
            int(np.argmax(model.predict(np.eye(4, dtype=np.float32)[arm], deterministic=True)[0]))
            for arm in range(4)
        }
        return scores[-1][1] >= 0.95 and chosen == {0, 1, 2, 3}

    assert len(seeds_that_learn(learns, [0, 1, 2], k=2)) == 2


@pytest.mark.parametrize("algo", [TD3, SAC], ids=["TD3", "SAC"])
def test_learns_cartpole_and_the_deployed_policy_scores_the_same_on_the_raw_env(algo):
    """2 of n seeds reach a greedy mean return (10 episodes) of ``target`` within the budget.

    Random play scores about 22, a greedy policy stuck on one side 9.4. Scored
    every 1k steps, seeds 0-4 traced to 15k; the first score at the target, at
    seeds 0, 1, 2, 3, 4, here (under ``ATEN_CPU_CAPABILITY=default``):

    * TD3, target 100, seeds 0-3 tried, budget 6k: 9k, 3k, 2k, 5k, 4k
      (8k, 3k, 2k, 6k, 5k). TD3 plateaus at 100-250 and is unstable (seed 2
      under default: 385 at 5k, 65 at 6k), so its target is 100;
    * SAC, target 150, seeds 0-2 tried, budget 6k: 2k, 1k, 2k, 3k, 2k
      (2k, 2k, 2k, 2k, 2k); 200 first at 11k, 1k, 3k, 3k, 3k (12k, 5k, 3k, 4k,
      3k), so 200 would need a 12k budget.

    The last model trained (it learned) is then deployed on the raw env: the same returns.
    """
    target, budget, seeds = {TD3: (100, 6_000, [0, 1, 2, 3]), SAC: (150, 6_000, [0, 1, 2])}[algo]
    models: list[BaseAlgorithm] = []

    def learns(seed: int) -> bool:
        model, score = cartpole_run(algo, seed)
        models.append(model)
        scores = learn_until(model, budget, 1_000, score, target)
        print(f"{algo.__name__} CartPole, seed {seed}: greedy mean return {scores}")
        return scores[-1][1] >= target

    assert len(seeds_that_learn(learns, seeds, k=2)) == 2
    learned = models[-1]  # the search stops at a seed that learned
    greedy = saei.make("CartPole-v1", sampling="greedy")
    surrogate = greedy_returns(learned, greedy, 10)
    raw = evaluate_on_task(
        learned, gym.make("CartPole-v1"), n_episodes=10, sampling="greedy", seed=0, env=greedy
    )
    assert raw == surrogate
