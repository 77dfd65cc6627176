"""Action masks that leave no legal choice, or hold something other than 0 and 1, are refused."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.vector import AutoresetMode

from saei import SurrogateProbabilityEnv, TaskPolicy
from saei.vector import SurrogateProbabilityVectorEnv
from tests.helpers import SpaceEnv

NESTED = spaces.Tuple([spaces.Discrete(3), spaces.Dict({"grid": spaces.MultiDiscrete([2, 2])})])

#: (task space, a mask whose entries are not 0 or 1, the ValueError's message).
BAD_ENTRIES = {
    "nan": (spaces.Discrete(3), np.array([1.0, np.nan, 0.0]), r"must hold 0 or 1.*nan"),
    "None": (spaces.Discrete(3), np.array([1, None, 0]), r"must hold 0 or 1.*None"),
    "two": (spaces.Discrete(3), np.array([1, 2, 0], np.int8), r"must hold 0 or 1.*2"),
    "half": (spaces.MultiDiscrete([2, 2]), np.array([1, 0.5, 1, 1]), r"must hold 0 or 1.*0\.5"),
    "leaf nan": (
        NESTED,
        (np.array([1.0, np.nan, 0.0]), None),
        r"mask of the Discrete\(3\) leaf at path \(0,\) must hold 0 or 1.*nan",
    ),
    "leaf None": (
        NESTED,
        (None, {"grid": [1, None, 1, 1]}),
        r"leaf at path \(1, 'grid'\) must hold 0 or 1.*None",
    ),
}
#: (task space, a mask that allows no action in some component, the ValueError's message).
NOTHING_ALLOWED = {
    "discrete": (spaces.Discrete(3), np.zeros(3, np.int8), r"allows no action.*\[0, 0, 0\]"),
    "multidiscrete": (
        spaces.MultiDiscrete([2, 2]),
        np.array([1, 0, 0, 0], np.int8),
        r"allows no action in component 1",
    ),
    "leaf": (
        NESTED,
        (None, {"grid": np.array([0, 1, 0, 0], np.int8)}),
        r"mask of the MultiDiscrete\(\[2 2\]\) leaf at path \(1, 'grid'\) allows no action "
        r"in component 1",
    ),
}
BAD_MASKS = {**BAD_ENTRIES, **{f"nothing allowed: {k}": v for k, v in NOTHING_ALLOWED.items()}}


def surrogate_action(space: spaces.Space[Any]) -> np.ndarray:
    return np.ones(spaces.flatdim(space))


@pytest.mark.parametrize("case", BAD_MASKS)
def test_the_single_env_refuses_the_mask_naming_it_and_steps_nothing(case):
    space, mask, match = BAD_MASKS[case]
    task = SpaceEnv(space, [mask])
    env = SurrogateProbabilityEnv(task)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(surrogate_action(space))
    assert task.actions == []


@pytest.mark.parametrize("case", BAD_MASKS)
def test_the_vector_env_refuses_the_mask_naming_it(case):
    space, mask, match = BAD_MASKS[case]
    envs = gym.vector.SyncVectorEnv([lambda: SpaceEnv(space), lambda: SpaceEnv(space, [mask])])
    vector = SurrogateProbabilityVectorEnv(envs)
    match = "(?s)row 1.*" + (match if case in BAD_ENTRIES else "allows no action")
    with pytest.raises(ValueError, match=match):
        vector.reset(seed=0)
        vector.step(np.stack([surrogate_action(space)] * 2))
    assert [env.actions for env in envs.envs] == [[], []]


@pytest.mark.parametrize("case", BAD_MASKS)
def test_task_policy_refuses_the_mask_naming_it(case):
    space, mask, match = BAD_MASKS[case]
    policy = TaskPolicy(lambda obs: surrogate_action(space), env=SpaceEnv(space))
    with pytest.raises(ValueError, match=match):
        policy(np.zeros(1), mask)


def test_a_batch_names_the_row_whose_mask_allows_nothing():
    envs = gym.vector.SyncVectorEnv(
        [
            lambda m=m: SpaceEnv(spaces.Discrete(3), [np.array(m, np.int8)])
            for m in ([0, 1, 0], [0, 0, 0])
        ]
    )
    vector = SurrogateProbabilityVectorEnv(envs)
    with pytest.raises(ValueError, match=r"action mask of row 1 allows no action"):
        vector.reset(seed=0)
        vector.step(np.ones((2, 3)))


class EndsWithoutChoices(gym.Env):
    """A 2-step episode whose last step reports an all-zero mask, as board games do at the end."""

    observation_space = spaces.Box(0.0, 1.0, (1,), np.float32)
    action_space = spaces.Discrete(3)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1, np.float32), {"action_mask": np.array([0, 1, 1], np.int8)}

    def step(self, action):
        assert action != 0, "a masked action reached the task"
        self.t += 1
        mask = np.zeros(3, np.int8) if self.t == 2 else np.array([0, 1, 1], np.int8)
        return np.zeros(1, np.float32), 0.0, self.t == 2, False, {"action_mask": mask}


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_a_vector_env_reads_no_mask_from_a_sub_env_whose_action_is_ignored(mode):
    envs = gym.vector.SyncVectorEnv([EndsWithoutChoices] * 2, autoreset_mode=mode)
    vector = SurrogateProbabilityVectorEnv(envs)
    vector.reset(seed=0)
    for _ in range(7):  # through three resets
        vector.step(np.ones((2, 3)))
