"""Small envs and statistics shared by the tests."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import gymnasium as gym
import numpy as np
from scipy import stats

TAXI_ID = "Taxi-v4" if "Taxi-v4" in gym.registry else "Taxi-v3"
#: Significance of every chi-square test: at a fixed seed the test is
#: deterministic; a correct sampler fails it with probability 1e-3 per seed.
ALPHA = 1e-3


def load_benchmark(name: str) -> ModuleType:
    """The script ``benchmarks/<name>.py`` imported as the module ``name``."""
    path = Path(__file__).resolve().parents[1] / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


class GridMultiDiscreteEnv(gym.Env[np.ndarray, np.ndarray]):
    """A tiny env with a ``MultiDiscrete([3, 2])`` action space (start ``[-1, 0]``).

    The observation records the last action; episodes last 20 steps; the
    reward is random (from ``self.np_random``) so the env's own stream is
    observable in trajectories.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self) -> None:
        self.action_space = gym.spaces.MultiDiscrete([3, 2], start=[-1, 0])
        self.observation_space = gym.spaces.Box(-1.0, 2.0, (2,), np.float32)
        self._t = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._t = 0
        return np.zeros(2, np.float32), {}

    def step(self, action: np.ndarray):
        assert self.action_space.contains(action), action
        self._t += 1
        reward = float(self.np_random.random())
        return np.asarray(action, np.float32), reward, False, self._t >= 20, {}


def chi_square_pvalue(counts: np.ndarray, probs: np.ndarray) -> float:
    """p-value of observed ``counts`` against ``probs`` (zero-probability cells dropped).

    Cells of probability zero must have no counts (checked by the callers).
    """
    keep = probs > 0
    if keep.sum() == 1:  # a single possible outcome: all counts must fall on it
        return 1.0 if counts[~keep].sum() == 0 else 0.0
    expected = probs[keep] * counts.sum()
    return float(stats.chisquare(counts[keep], expected).pvalue)


def small_expected_pvalue(counts: np.ndarray, probs: np.ndarray) -> float:
    """:func:`chi_square_pvalue` that stays valid where cells expect fewer than 5 counts.

    Such cells are pooled and their total is tested exactly (binomial tails); the
    other cells, given their total, by chi-square; the smaller p-value doubled
    (Bonferroni). Needed when random probabilities come close to 0: one count
    where 0.02 were expected is not evidence against the sampler.
    """
    keep = probs > 0
    counts, probs = counts[keep], probs[keep]
    n = int(counts.sum())
    rare = probs * n < 5
    if not rare.any():
        return chi_square_pvalue(counts, probs)
    k, q = int(counts[rare].sum()), float(probs[rare].sum())
    # both binomial tails, doubled (binomtest overflows for q near the smallest float)
    p_rare = min(1.0, 2.0 * float(min(stats.binom.sf(k - 1, n, q), stats.binom.cdf(k, n, q))))
    if (~rare).sum() < 2:
        return p_rare
    p_common = chi_square_pvalue(counts[~rare], probs[~rare] / probs[~rare].sum())
    return min(1.0, 2.0 * min(p_rare, p_common))


class Arms(gym.Env[np.ndarray, int]):
    """A one-state env with ``Discrete(n, start)`` (or any given) actions; never terminates."""

    observation_space = gym.spaces.Box(0.0, 1.0, (1,), np.float32)

    def __init__(self, n: int | gym.Space[Any], start: int = 0) -> None:
        self.action_space = gym.spaces.Discrete(n, start=start) if isinstance(n, int) else n

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        return np.zeros(1, np.float32), {}

    def step(self, action: int):
        assert self.action_space.contains(action), action
        return np.zeros(1, np.float32), 0.0, False, False, {}


class SpaceEnv(gym.Env[np.ndarray, Any]):
    """An env with any action space: it checks every action and counts its steps.

    The observation is a draw from ``self.np_random`` and the reward the sum of
    the flattened action, so trajectories show both the env's stream and the
    actions taken; episodes last 10 steps. ``masks`` (a list, cycled) are
    reported as ``info["action_mask"]`` from ``reset`` on.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, action_space: gym.Space[Any], masks: list[Any] | None = None) -> None:
        self.action_space = action_space
        self.observation_space = gym.spaces.Box(0.0, 1.0, (1,), np.float32)
        self.masks = masks
        self.actions: list[Any] = []
        self._t = 0

    def _info(self) -> dict[str, Any]:
        if self.masks is None:
            return {}
        return {"action_mask": self.masks[self._t % len(self.masks)]}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._t = 0
        return self.np_random.random(1).astype(np.float32), self._info()

    def step(self, action: Any):
        assert self.action_space.contains(action), (action, self.action_space)
        self.actions.append(action)
        self._t += 1
        reward = float(np.sum(gym.spaces.flatten(self.action_space, action)))
        obs = self.np_random.random(1).astype(np.float32)
        return obs, reward, False, self._t >= 10, self._info()
