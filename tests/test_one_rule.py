"""One rule: the same action gives the same bits whatever carries it.

An ndarray or a list, float64 or float32, a single env or one row of a vector
env, ``TaskPolicy``: each normalisation (and the softmax) must give
bit-identical ``action_probs``, and the same seed must draw the same task
actions.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from saei import SurrogateLogitEnv, SurrogateProbabilityEnv, TaskPolicy
from saei.vector import SurrogateLogitVectorEnv, SurrogateProbabilityVectorEnv
from tests.helpers import Arms

MAPS: dict[str, tuple[Any, Any, dict[str, Any]]] = {
    "sum": (SurrogateProbabilityEnv, SurrogateProbabilityVectorEnv, {"normalization": "sum"}),
    "project": (
        SurrogateProbabilityEnv,
        SurrogateProbabilityVectorEnv,
        {"normalization": "project"},
    ),
    "softmax": (SurrogateLogitEnv, SurrogateLogitVectorEnv, {"temperature": 0.7}),
}


def single_probs(name: str, n: int, action: Any) -> np.ndarray:
    wrapper, _, options = MAPS[name]
    env = wrapper(Arms(n), **options)
    env.reset(seed=0)
    return env.step(action)[-1]["action_probs"]


def vector_probs(name: str, n: int, rows: np.ndarray, row: int) -> np.ndarray:
    _, wrapper, options = MAPS[name]
    envs = wrapper(gym.vector.SyncVectorEnv([lambda: Arms(n)] * len(rows)), **options)
    envs.reset(seed=0)
    return envs.step(rows)[-1]["action_probs"][row]


def bits(array: np.ndarray) -> bytes:
    """The exact bytes (so -0.0 differs from 0.0, and NaN from everything)."""
    return np.ascontiguousarray(array, dtype=np.float64).tobytes()


actions = st.integers(1, 20).flatmap(
    lambda n: hnp.arrays(np.float64, n, elements=st.floats(-1e3, 1e3, allow_nan=False))
)
float32_actions = st.integers(1, 20).flatmap(
    lambda n: hnp.arrays(np.float32, n, elements=st.floats(0.0, 10.0, width=32))
)


@pytest.mark.parametrize("name", MAPS)
@given(action=actions, other=st.floats(-5.0, 5.0))
def test_every_input_type_and_wrapper_gives_the_same_bits(name, action, other):
    n = action.size
    positive = np.abs(action) if name == "sum" else action  # the sum fast path too
    for x in (action, positive):
        reference = bits(single_probs(name, n, x))  # ndarray (fast path where it applies)
        assert bits(single_probs(name, n, x.tolist())) == reference  # list
        assert bits(single_probs(name, n, tuple(x))) == reference
        assert bits(vector_probs(name, n, x[None], 0)) == reference  # one-env batch
        rows = np.stack([np.full(n, other), x, x[::-1]])
        assert bits(vector_probs(name, n, rows, 1)) == reference  # one row of three
        wrapper, _, options = MAPS[name]
        policy = TaskPolicy(lambda obs, x=x: x, env=wrapper(Arms(n), **options))
        assert bits(policy.probabilities(None)) == reference


@pytest.mark.parametrize("name", MAPS)
@given(action=float32_actions)
def test_float32_arrays_give_the_bits_of_their_float64_values(name, action):
    n = action.size
    reference = bits(single_probs(name, n, action.astype(np.float64).tolist()))
    assert bits(single_probs(name, n, action)) == reference
    assert bits(vector_probs(name, n, action[None], 0)) == reference


def test_eighteen_actions_from_list_and_ndarray_agree_over_many_steps():
    rng = np.random.default_rng(0)
    for _ in range(300):
        action = rng.random(18)
        assert bits(single_probs("sum", 18, action)) == bits(single_probs("sum", 18, list(action)))


@pytest.mark.parametrize("normalization", ["sum", "project", "strict"])
@pytest.mark.parametrize("container", [np.array, list], ids=["ndarray", "list"])
def test_negative_zero_comes_back_as_zero(normalization, container):
    env = SurrogateProbabilityEnv(Arms(2), normalization=normalization)
    env.reset(seed=0)
    probs = env.step(container([-0.0, 1.0]))[-1]["action_probs"]
    assert bits(probs) == bits(np.array([0.0, 1.0]))
    envs = SurrogateProbabilityVectorEnv(
        gym.vector.SyncVectorEnv([lambda: Arms(2)]), normalization=normalization
    )
    envs.reset(seed=0)
    assert bits(envs.step(np.array([[-0.0, 1.0]]))[-1]["action_probs"]) == bits(probs)


def rollout_single(env: gym.Env, actions: np.ndarray, seed: int) -> list[Any]:
    env.reset(seed=seed)
    return [env.step(a)[-1]["task_action"] for a in actions]


def rollout_vector(envs: Any, actions: np.ndarray, seed: int) -> list[Any]:
    envs.reset(seed=seed)
    return [envs.step(a[None])[-1]["task_action"][0] for a in actions]


@pytest.mark.parametrize("task", ["discrete", "multidiscrete"])
@pytest.mark.parametrize("seed", [0, 3])
def test_single_and_one_env_vector_wrappers_draw_the_same_task_actions(task, seed):
    space = 4 if task == "discrete" else gym.spaces.MultiDiscrete([3, 2], start=[-1, 0])
    size = 4 if task == "discrete" else 5
    # 600 steps: past the single wrapper's first block of 256 uniforms.
    actions = np.random.default_rng(1).random((600, size))
    single = SurrogateProbabilityEnv(Arms(space))
    envs = SurrogateProbabilityVectorEnv(gym.vector.SyncVectorEnv([lambda: Arms(space)]))
    first = rollout_single(single, actions, seed)
    second = rollout_vector(envs, actions, seed)
    assert len({str(a) for a in first}) > 1
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a, b)
    # A second seeded reset restarts both streams alike.
    np.testing.assert_array_equal(
        rollout_single(single, actions[:50], seed + 1),
        rollout_vector(envs, actions[:50], seed + 1),
    )


def test_strict_wrappers_accept_a_float16_probability_vector_in_any_container():
    p16 = np.array([0.1, 0.9], dtype=np.float16)
    env = SurrogateProbabilityEnv(Arms(2), normalization="strict")
    envs = SurrogateProbabilityVectorEnv(
        gym.vector.SyncVectorEnv([lambda: Arms(2)]), normalization="strict"
    )
    env.reset(seed=0)
    envs.reset(seed=0)
    reference = bits(env.step(p16)[-1]["action_probs"])
    assert bits(env.step(p16.astype(np.float64).tolist())[-1]["action_probs"]) == reference
    assert bits(envs.step(p16[None])[-1]["action_probs"][0]) == reference
