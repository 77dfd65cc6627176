"""saei.integrations.sb3: SB3's checker, the one-hot replay buffer, deployment."""

from __future__ import annotations

import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import DQN, SAC, TD3
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.env_util import make_vec_env

import saei
from saei.integrations.sb3 import (
    OneHotDictReplayBuffer,
    OneHotNStepReplayBuffer,
    OneHotReplayBuffer,
    deploy,
    evaluate_on_task,
    scaled_one_hot,
)
from saei.spaces import ActionLayout
from tests.helpers import TAXI_ID, GridMultiDiscreteEnv

torch.set_num_threads(1)


def tiny() -> dict:
    """Fresh small-net policy kwargs (SB3 adds keys to the dict it is given)."""
    return {"net_arch": [16]}


class RecordInfos(BaseCallback):
    """Keeps, per env step, the infos and the actions SB3 meant to store."""

    def __init__(self) -> None:
        super().__init__()
        self.task_actions: list[list[object]] = []
        self.agent_actions: list[np.ndarray] = []

    def _on_step(self) -> bool:
        self.task_actions.append([info["task_action"] for info in self.locals["infos"]])
        self.agent_actions.append(np.array(self.locals["buffer_actions"]))
        return True


def expected_one_hot(task_actions, sizes, starts):
    """+1 at each block's sampled action, -1 elsewhere (written out, not via the library)."""
    rows = []
    for action in task_actions:
        row = []
        for value, n, s in zip(np.atleast_1d(action), sizes, starts, strict=True):
            block = -np.ones(n, np.float32)
            block[int(value) - s] = 1.0
            row.append(block)
        rows.append(np.concatenate(row))
    return np.stack(rows)


@pytest.mark.parametrize(
    "make_env",
    [
        lambda: saei.make("CartPole-v1"),
        lambda: saei.make("Acrobot-v1", normalization="project"),
        lambda: saei.make("CartPole-v1", surrogate="logit", bound=5.0),
        lambda: saei.make(TAXI_ID),
        lambda: saei.SurrogateProbabilityEnv(GridMultiDiscreteEnv()),
    ],
    ids=["cartpole", "acrobot-project", "cartpole-logit", "taxi", "multidiscrete"],
)
def test_sb3_check_env_passes_on_surrogate_envs(make_env):
    check_env(make_env(), warn=True)


@pytest.mark.parametrize("n_envs", [1, 4])
@pytest.mark.parametrize("algo", [TD3, SAC])
def test_buffer_stores_exactly_the_scaled_one_hot_of_the_sampled_action(algo, n_envs):
    env = make_vec_env(lambda: saei.make("CartPole-v1"), n_envs=n_envs, seed=0)
    model = algo(
        "MlpPolicy",
        env,
        replay_buffer_class=OneHotReplayBuffer,
        learning_starts=40,
        train_freq=1,
        policy_kwargs=tiny(),
        seed=0,
        device="cpu",
    )
    record = RecordInfos()
    model.learn(120 * n_envs, callback=record)
    steps = len(record.task_actions)
    stored = model.replay_buffer.actions[:steps]
    assert stored.shape == (steps, n_envs, 2)
    for t, actions in enumerate(record.task_actions):
        np.testing.assert_array_equal(stored[t], expected_one_hot(actions, [2], [0]))
    # the agent's own actions were probability vectors, not one-hots: relabelling happened
    assert not np.all(np.abs(np.stack(record.agent_actions)) == 1.0)
    # and the one-hot is policy.scale_action(one_hot) of the Box(0, 1) surrogate
    one_hot = (stored + 1.0) / 2.0
    np.testing.assert_allclose(model.policy.scale_action(one_hot), stored)


def test_the_n_step_variant_stores_one_hots_and_trains_on_n_step_returns():
    env = make_vec_env(lambda: saei.make("CartPole-v1"), n_envs=2, seed=0)
    model = SAC(
        "MlpPolicy",
        env,
        replay_buffer_class=OneHotNStepReplayBuffer,
        replay_buffer_kwargs={"n_steps": 3, "gamma": 0.9},
        learning_starts=40,
        policy_kwargs=tiny(),
        seed=0,
        device="cpu",
    )
    record = RecordInfos()
    model.learn(160, callback=record)
    buffer = model.replay_buffer
    assert (buffer.n_steps, buffer.gamma) == (3, 0.9)
    for t, actions in enumerate(record.task_actions):
        np.testing.assert_array_equal(buffer.actions[t], expected_one_hot(actions, [2], [0]))
    batch = buffer.sample(16)
    assert set(np.unique(batch.actions.numpy())) == {-1.0, 1.0}
    # CartPole pays 1 per step: a 3-step return is 1 + 0.9 + 0.81 unless the episode ended
    assert np.isclose(batch.rewards.numpy(), 2.71).any()


def test_each_env_of_a_vector_env_is_relabelled_from_its_own_info():
    buffer = OneHotReplayBuffer(
        10, gym.spaces.Box(-1, 1, (1,)), gym.spaces.Box(0, 1, (3,)), device="cpu", n_envs=4
    )
    infos = [{"task_action": a} for a in (2, 0, 1, 2)]
    zeros = np.zeros((4, 1), np.float32)
    buffer.add(zeros, zeros, np.zeros((4, 3)), np.zeros(4), np.zeros(4), infos)
    np.testing.assert_array_equal(
        buffer.actions[0],
        [[-1, -1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]],
    )


def test_multidiscrete_blocks_with_start_are_one_hot_per_component():
    task = GridMultiDiscreteEnv()  # MultiDiscrete([3, 2], start=[-1, 0])
    env = make_vec_env(lambda: saei.SurrogateProbabilityEnv(GridMultiDiscreteEnv()), n_envs=2)
    model = SAC(
        "MlpPolicy",
        env,
        replay_buffer_class=OneHotReplayBuffer,
        replay_buffer_kwargs={"task_action_space": task.action_space},
        learning_starts=30,
        policy_kwargs=tiny(),
        seed=1,
        device="cpu",
    )
    record = RecordInfos()
    model.learn(100, callback=record)
    assert len(record.task_actions) == 50  # 100 steps, 2 envs
    for t, actions in enumerate(record.task_actions):
        expected = expected_one_hot(actions, [3, 2], [-1, 0])
        np.testing.assert_array_equal(model.replay_buffer.actions[t], expected)


def test_discrete_with_start_needs_the_task_space_and_then_works():
    layout = ActionLayout.from_space(gym.spaces.Discrete(3, start=-1))
    np.testing.assert_array_equal(scaled_one_hot([-1, 1], layout), [[1, -1, -1], [-1, -1, 1]])
    buffer = OneHotReplayBuffer(4, gym.spaces.Box(-1, 1, (1,)), gym.spaces.Box(0, 1, (3,)))
    zeros = np.zeros((1, 1), np.float32)
    with pytest.raises(ValueError, match="task action -1 of env 0 is not an action of Discrete"):
        buffer.add(zeros, zeros, np.zeros((1, 3)), np.zeros(1), np.zeros(1), [{"task_action": -1}])


def test_a_non_surrogate_env_is_refused_with_a_clear_message():
    model = TD3(
        "MlpPolicy",
        "Pendulum-v1",
        replay_buffer_class=OneHotReplayBuffer,
        learning_starts=10,
        policy_kwargs=tiny(),
        seed=0,
        device="cpu",
    )
    with pytest.raises(TypeError, match=r"needs a surrogate env .* has no 'task_action'"):
        model.learn(5)


def test_a_discrete_action_learner_is_refused_at_construction():
    with pytest.raises(TypeError, match="needs the 1-D Box action space of a surrogate env"):
        DQN("MlpPolicy", "CartPole-v1", replay_buffer_class=OneHotReplayBuffer, device="cpu")


def test_a_task_space_of_the_wrong_size_is_refused():
    with pytest.raises(ValueError, match="has 5 surrogate entries, but the agent's action space"):
        OneHotReplayBuffer(
            4,
            gym.spaces.Box(-1, 1, (1,)),
            gym.spaces.Box(0, 1, (3,)),
            task_action_space=gym.spaces.MultiDiscrete([3, 2]),
        )


def test_dict_observations_and_memory_optimised_variant():
    buffer = OneHotDictReplayBuffer(
        4,
        gym.spaces.Dict({"x": gym.spaces.Box(-1, 1, (2,))}),
        gym.spaces.Box(-10, 10, (2,)),
        device="cpu",
    )
    obs = {"x": np.zeros((1, 2), np.float32)}
    buffer.add(obs, obs, np.zeros((1, 2)), np.zeros(1), np.zeros(1), [{"task_action": 0}])
    np.testing.assert_array_equal(buffer.actions[0], [[1, -1]])
    with pytest.raises(TypeError, match="has no 'task_action'"):
        buffer.add(obs, obs, np.zeros((1, 2)), np.zeros(1), np.zeros(1), [{}])
    small = OneHotReplayBuffer(
        4,
        gym.spaces.Box(-1, 1, (1,)),
        gym.spaces.Box(0, 1, (2,)),
        optimize_memory_usage=True,
        handle_timeout_termination=False,
    )
    zeros = np.zeros((1, 1), np.float32)
    small.add(zeros, zeros, np.zeros((1, 2)), np.zeros(1), np.zeros(1), [{"task_action": 1}])
    np.testing.assert_array_equal(small.actions[0], [[-1, 1]])


def test_deploy_uses_the_training_envs_softmax_and_is_greedy_or_sampled():
    env = saei.make("CartPole-v1", surrogate="logit", bound=5.0)
    model = SAC("MlpPolicy", env, policy_kwargs=tiny(), seed=0, device="cpu")
    obs, _ = gym.make("CartPole-v1").reset(seed=3)
    logits = model.predict(obs, deterministic=True)[0]
    greedy = deploy(model, sampling="greedy")
    probs = np.exp(logits - logits.max()) / np.exp(logits - logits.max()).sum()
    np.testing.assert_allclose(greedy.probabilities(obs), probs, rtol=1e-6)
    assert greedy(obs) == int(np.argmax(logits))
    a = deploy(model, sampling="sample", seed=7)
    b = deploy(model, sampling="sample", seed=7)
    assert [a(obs) for _ in range(50)] == [b(obs) for _ in range(50)]
    with pytest.raises(ValueError, match="sampling must be one of"):
        deploy(model, sampling="argmax")
    with pytest.raises(TypeError, match="a Box action space"):
        deploy(DQN("MlpPolicy", "CartPole-v1", device="cpu"))


def test_evaluate_on_task_is_reproducible_and_honours_action_masks():
    env = saei.make(TAXI_ID)
    model = SAC("MlpPolicy", env, policy_kwargs=tiny(), seed=0, device="cpu")
    task = gym.make(TAXI_ID, max_episode_steps=30)
    first = evaluate_on_task(model, task, n_episodes=3, sampling="sample", seed=5)
    assert first == evaluate_on_task(model, task, n_episodes=3, sampling="sample", seed=5)
    # the mask removes illegal pickups and drop-offs (-10 each): at worst -1 per step
    assert min(first) >= -30
    with pytest.raises(ValueError, match="^n_episodes must be an int >= 1, received 0$"):
        evaluate_on_task(model, task, n_episodes=0)
    with pytest.raises(ValueError, match="^seed must be an int >= 0 or None, received -1$"):
        evaluate_on_task(model, task, seed=-1)


OBS_SPACE = gym.spaces.Box(-1, 1, (1,))
AGENT_ACTION = np.array([[-0.4, 0.4]], np.float32)  # scale_action([0.3, 0.7])


def fill(buffer, n=4):
    """``n`` identical transitions: agent action [0.3, 0.7], sampled task action 1."""
    zeros = np.zeros((1, 1), np.float32)
    for _ in range(n):
        buffer.add(zeros, zeros, AGENT_ACTION, np.zeros(1), np.zeros(1), [{"task_action": 1}])
    return buffer


def icl_inputs(buffer):
    """The critic inputs of one minibatch; the replay indices drawn from a fixed stream."""
    np.random.seed(1)  # noqa: NPY002 - SB3's sample() draws its indices from NumPy's global stream
    return buffer.sample(32).actions.numpy()


def test_store_interpolated_is_icl_and_critic_input_is_its_deprecated_spelling():
    box = gym.spaces.Box(0, 1, (2,))
    icl = fill(OneHotReplayBuffer(8, OBS_SPACE, box, store="interpolated", icl_seed=3))
    x = icl_inputs(icl)
    # each input lies between the agent's action and the one-hot [-1, 1], with varied weights
    assert np.all((x[:, 0] >= -1) & (x[:, 0] <= -0.4)) and np.allclose(x.sum(1), 0, atol=1e-6)
    assert len(np.unique(x[:, 0])) > 1
    with pytest.warns(
        DeprecationWarning, match="critic_input=.*deprecated, use store='interpolated'"
    ):
        old = fill(OneHotReplayBuffer(8, OBS_SPACE, box, critic_input="interpolated", icl_seed=3))
    np.testing.assert_array_equal(icl_inputs(old), x)
    assert old.store == "interpolated"
    plain = fill(OneHotReplayBuffer(8, OBS_SPACE, box))
    assert plain.store == "onehot" and set(np.unique(icl_inputs(plain))) == {-1.0, 1.0}


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"store": "probs"}, "store must be one of ('onehot', 'interpolated'), received 'probs'"),
        (
            {"critic_input": "x"},
            "critic_input must be one of ('onehot', 'interpolated'), received 'x'",
        ),
    ],
)
def test_an_unknown_store_is_refused(kwargs, message):
    message = message.format(("onehot", "interpolated"))
    with pytest.raises(ValueError, match=f"^OneHotReplayBuffer: {re.escape(message)}$"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            OneHotReplayBuffer(8, OBS_SPACE, gym.spaces.Box(0, 1, (2,)), **kwargs)


def icl_model(seed, icl_seed):
    return TD3(
        "MlpPolicy",
        saei.make("CartPole-v1"),
        replay_buffer_class=OneHotReplayBuffer,
        replay_buffer_kwargs={"store": "interpolated", "icl_seed": icl_seed},
        policy_kwargs=tiny(),
        seed=seed,
        device="cpu",
    )


def test_icl_seed_reproduces_the_icl_weights_inside_an_sb3_model():
    first = icl_inputs(fill(icl_model(seed=5, icl_seed=5).replay_buffer))
    again = icl_inputs(fill(icl_model(seed=5, icl_seed=5).replay_buffer))
    other = icl_inputs(fill(icl_model(seed=5, icl_seed=6).replay_buffer))
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)


@pytest.mark.parametrize(
    ("icl_seed", "error"),
    [(None, TypeError), (1.5, TypeError), ("3", TypeError), (True, TypeError), (-1, ValueError)],
)
def test_icl_without_an_int_icl_seed_is_refused_with_one_line(icl_seed, error):
    message = "OneHotReplayBuffer: store='interpolated' needs icl_seed=INT >= 0, the seed"
    with pytest.raises(
        error, match=f"^{re.escape(message)}.*received {re.escape(repr(icl_seed))}$"
    ):
        OneHotReplayBuffer(
            8, OBS_SPACE, gym.spaces.Box(0, 1, (2,)), store="interpolated", icl_seed=icl_seed
        )


N_STEP = {"n_steps": 2, "gamma": 0.9}


@pytest.mark.parametrize(
    ("buffer_class", "obs_space", "extra"),
    [
        (OneHotNStepReplayBuffer, OBS_SPACE, N_STEP),
        (OneHotDictReplayBuffer, gym.spaces.Dict({"x": OBS_SPACE}), {}),
    ],
    ids=["n-step", "dict"],
)
def test_the_n_step_and_dict_buffers_refuse_icl_with_their_own_message(
    buffer_class, obs_space, extra
):
    box = gym.spaces.Box(0, 1, (2,))
    name = buffer_class.__name__
    with pytest.raises(ValueError, match=re.escape(
        f"{name}: store must be one of ('onehot',), received 'interpolated' "
        "(ICL, store='interpolated', needs OneHotReplayBuffer)"
    )):  # fmt: skip
        buffer_class(8, obs_space, box, store="interpolated", **extra)
    with pytest.raises(TypeError, match=re.escape(
        f"{name} got icl_seed, which is for store='interpolated' (ICL), "
        "a store of OneHotReplayBuffer only"
    )):  # fmt: skip
        buffer_class(8, obs_space, box, icl_seed=0, **extra)
    assert buffer_class(8, obs_space, box, store="onehot", **extra).store == "onehot"
