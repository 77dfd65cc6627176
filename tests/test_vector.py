"""SurrogateProbabilityVectorEnv: batched sampling over gymnasium.vector envs."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from saei.vector import SurrogateLogitVectorEnv, SurrogateProbabilityVectorEnv
from tests.helpers import ALPHA, TAXI_ID, GridMultiDiscreteEnv, chi_square_pvalue


def cartpoles(mode, num_envs=3, **kwargs):
    return gym.make_vec("CartPole-v1", num_envs=num_envs, vectorization_mode=mode, **kwargs)


@pytest.mark.parametrize("mode", ["sync", "async", "vector_entry_point"])
def test_every_vector_env_kind_is_wrapped(mode):
    envs = SurrogateProbabilityVectorEnv(cartpoles(mode))
    assert envs.single_action_space == gym.spaces.Box(0.0, 1.0, (2,), np.float32)
    assert envs.action_space == gym.spaces.Box(0.0, 1.0, (3, 2), np.float32)
    envs.reset(seed=0)
    actions = np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]], dtype=np.float32)
    _, _, _, _, infos = envs.step(actions)
    np.testing.assert_array_equal(infos["task_action"][:2], [0, 1])
    np.testing.assert_allclose(infos["action_probs"], actions)
    assert infos["action_probs"].dtype == np.float64
    np.testing.assert_array_equal(infos["_task_action"], [True] * 3)
    envs.close()


def test_sampled_frequencies_match_action_probs_in_every_sub_env():
    envs = SurrogateProbabilityVectorEnv(cartpoles("vector_entry_point", num_envs=4))
    envs.reset(seed=9)
    actions = np.array([[0.3, 0.7], [0.9, 0.1], [0.5, 0.5], [0.0, 1.0]])
    counts = np.zeros((4, 2), dtype=np.int64)
    for _ in range(4000):
        infos = envs.step(actions)[-1]
        counts[np.arange(4), infos["task_action"]] += 1
    for row in range(4):
        assert chi_square_pvalue(counts[row], actions[row]) > ALPHA
    assert counts[3, 0] == 0


def rollout(envs, seed, steps=40):
    envs.reset(seed=seed)
    out = []
    for _ in range(steps):
        obs, _, _, _, infos = envs.step(np.full((envs.num_envs, 2), 0.5))
        out.append((obs.copy(), infos["task_action"].copy()))
    return out


@pytest.mark.parametrize("seed", [5, [5, 6, 7]])
def test_reset_with_a_seed_reproduces_trajectories(seed):
    envs = SurrogateProbabilityVectorEnv(cartpoles("sync"))
    first, second = rollout(envs, seed), rollout(envs, seed)
    for (obs_a, act_a), (obs_b, act_b) in zip(first, second, strict=True):
        np.testing.assert_array_equal(obs_a, obs_b)
        np.testing.assert_array_equal(act_a, act_b)
    assert any((a != b).any() for (_, a), (_, b) in zip(first, rollout(envs, 8), strict=True))


@pytest.mark.parametrize("autoreset", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_autoreset_modes(autoreset):
    envs = SurrogateProbabilityVectorEnv(
        cartpoles("sync", num_envs=2, vector_kwargs={"autoreset_mode": autoreset})
    )
    envs.reset(seed=0)
    ended_before = np.zeros(2, bool)
    saw_reset = False
    for _ in range(200):
        _, _, terminated, truncated, infos = envs.step(np.array([[1.0, 0.0], [0.0, 1.0]]))
        if autoreset == AutoresetMode.NEXT_STEP:
            # A sub-env being reset ignores its action: it is not reported as acted on.
            np.testing.assert_array_equal(infos["_task_action"], ~ended_before)
            saw_reset |= ended_before.any()
        else:
            assert infos["_task_action"].all()
            saw_reset |= (terminated | truncated).any()
        ended_before = terminated | truncated
    assert saw_reset


def test_taxi_masks_are_respected_per_sub_env():
    envs = SurrogateProbabilityVectorEnv(gym.make_vec(TAXI_ID, num_envs=3))
    _, infos = envs.reset(seed=0)
    for _ in range(200):
        masks = infos["action_mask"].copy()
        _, _, _, _, infos = envs.step(np.ones((3, 6)))
        acted = infos["_task_action"]
        assert (masks[np.arange(3), infos["task_action"]][acted] == 1).all()


def test_multidiscrete_sub_envs():
    envs = SurrogateProbabilityVectorEnv(
        gym.vector.SyncVectorEnv([GridMultiDiscreteEnv, GridMultiDiscreteEnv])
    )
    assert envs.single_action_space.shape == (5,)
    envs.reset(seed=0)
    infos = envs.step(np.array([[1, 0, 0, 0, 1], [0, 0, 1, 1, 0]], dtype=np.float32))[-1]
    np.testing.assert_array_equal(infos["task_action"], [[-1, 1], [1, 0]])


def test_bad_batches_raise_and_step_nothing():
    envs = SurrogateProbabilityVectorEnv(cartpoles("sync"))
    envs.reset(seed=0)
    before = [e.unwrapped.state.copy() for e in envs.env.envs]
    with pytest.raises(ValueError, match="must have shape \\(3, 2\\)"):
        envs.step(np.full((2, 2), 0.5))
    with pytest.raises(ValueError, match="must be finite"):
        envs.step(np.array([[0.5, 0.5], [np.nan, 0.5], [0.5, 0.5]]))
    for env, state in zip(envs.env.envs, before, strict=True):
        np.testing.assert_array_equal(env.unwrapped.state, state)


def test_non_discrete_vector_envs_raise_type_error():
    with pytest.raises(TypeError, match="received Box"):
        SurrogateProbabilityVectorEnv(gym.make_vec("MountainCarContinuous-v0", num_envs=2))


def test_logit_vector_env_and_greedy_sampling():
    envs = SurrogateLogitVectorEnv(cartpoles("sync", num_envs=2), sampling="greedy", bound=4.0)
    assert envs.single_action_space == gym.spaces.Box(-4.0, 4.0, (2,), np.float32)
    envs.reset(seed=0)
    infos = envs.step(np.array([[3.0, 0.0], [0.0, 3.0]]))[-1]
    np.testing.assert_array_equal(infos["task_action"], [0, 1])
    with pytest.raises(ValueError, match="bound must be a positive finite float"):
        SurrogateLogitVectorEnv(cartpoles("sync"), bound=0.0)


def test_actions_method_samples_without_stepping():
    envs = SurrogateProbabilityVectorEnv(cartpoles("sync", num_envs=2), sampling="greedy")
    np.testing.assert_array_equal(envs.actions(np.array([[0.1, 0.9], [0.8, 0.2]])), [1, 0])


class MaskCheckingEnv(gym.Env):
    """Reports a fixed ``action_mask`` and records whether a masked action reached it."""

    observation_space = gym.spaces.Box(0.0, 1.0, (1,), np.float32)

    def __init__(self, action_space, mask):
        self.action_space = action_space
        self.mask = mask
        self.masked_actions = []

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(1, np.float32), {"action_mask": self.mask}

    def step(self, action):
        choice = action if isinstance(self.action_space, gym.spaces.Discrete) else action[0]
        if self.mask_of_choice()[choice] == 0:
            self.masked_actions.append(action)
        return np.zeros(1, np.float32), 0.0, False, False, {"action_mask": self.mask}

    def mask_of_choice(self):
        return self.mask if isinstance(self.action_space, gym.spaces.Discrete) else self.mask[0]


PARTIAL_RESET_SPACES = {
    "discrete": (gym.spaces.Discrete(3), np.array([0, 0, 1], np.int8)),
    "composite": (
        gym.spaces.Tuple([gym.spaces.Discrete(3), gym.spaces.Box(-1.0, 1.0)]),
        (np.array([0, 0, 1], np.int8), None),
    ),
}


@pytest.mark.parametrize("name", PARTIAL_RESET_SPACES)
def test_a_partial_reset_keeps_the_masks_of_the_sub_envs_it_did_not_reset(name):
    space, mask = PARTIAL_RESET_SPACES[name]
    envs = gym.vector.SyncVectorEnv(
        [lambda: MaskCheckingEnv(space, mask)] * 2, autoreset_mode=AutoresetMode.DISABLED
    )
    vector = SurrogateProbabilityVectorEnv(envs)
    vector.reset(seed=0)
    actions = np.zeros((2, vector.single_action_space.shape[0]))
    actions[:, 0] = 1.0  # all the mass on action 0, which both masks forbid
    vector.step(actions)
    vector.reset(options={"reset_mask": np.array([False, True])})
    for _ in range(5):
        vector.step(actions)
    assert [env.masked_actions for env in envs.envs] == [[], []]
