"""The cheap single-env step: the same results and the same errors as the full path.

A float16/32/64 ndarray of the right shape takes the pure-Python fast path; a
list of the same values takes the full NumPy path. A small unmasked batch is
sampled row by row on that fast path, a large one in one NumPy pass. Whatever the fast path
does early (refusing a negative entry mid-sum, finding a logit's peak while
it checks finiteness), both must give the same probabilities, the same task
actions from the same seed, and the same error for a bad action.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from saei import SurrogateLogitEnv, SurrogateProbabilityEnv
from saei.sampling import ActionSampler
from saei.simplex import SimplexNormalization
from saei.spaces import ActionLayout
from saei.vector import SurrogateProbabilityVectorEnv
from tests import helpers


class Arms(helpers.Arms):
    """``tests.helpers.Arms`` with ``Discrete(n, start=-1)``: the start offset on every path."""

    def __init__(self, n: int) -> None:
        super().__init__(n, start=-1)


def _steps(env: gym.Env, actions: list[Any]) -> list[tuple[int, np.ndarray]]:
    """``(task_action, action_probs)`` of each action, from ``reset(seed=7)``."""
    env.reset(seed=7)
    out = []
    for action in actions:
        info = env.step(action)[-1]
        out.append((info["task_action"], info["action_probs"]))
    return out


def _assert_same(fast: list[tuple[int, np.ndarray]], full: list[tuple[int, np.ndarray]]) -> None:
    for (fast_action, fast_probs), (full_action, full_probs) in zip(fast, full, strict=True):
        assert fast_action == full_action
        assert fast_probs.dtype == full_probs.dtype == np.float64
        assert fast_probs.tobytes() == full_probs.tobytes()  # bits, signs of zeros included


PROBABILITY_ACTIONS = [
    [0.2, 0.3, 0.5],
    [0.0, -0.0, 1.0],  # -0.0 comes back as 0.0
    [0.5, -0.25, 0.5],  # a negative entry: clipped (the fast path refuses it mid-sum)
    [-1.0, -2.0, -0.5],  # no positive entry: uniform
    [1e308, 1e308, 1e308],  # the sum overflows: rescaled
    [0.0, 0.0, 3.0],
]


@pytest.mark.parametrize("dtype", [np.float64, np.float32, np.float16])
def test_probability_steps_agree_with_the_full_path(dtype):
    with np.errstate(over="ignore"):  # 1e308 is beyond float32 and float16
        actions = [a for a in PROBABILITY_ACTIONS if np.isfinite(np.asarray(a, dtype)).all()]
    fast = _steps(SurrogateProbabilityEnv(Arms(3)), [np.asarray(a, dtype) for a in actions])
    full = _steps(
        SurrogateProbabilityEnv(Arms(3)),
        [np.asarray(a, dtype).tolist() for a in actions],
    )
    _assert_same(fast, full)
    zero = fast[1][1]
    assert not np.signbit(zero).any()
    assert fast[2][1][1] == 0.0
    np.testing.assert_array_equal(fast[3][1], np.full(3, 1 / 3))


LOGIT_ACTIONS = [
    [0.0, np.log(3.0), -1.0],
    [2.0, 5.0, 5.0],  # tied peaks, not first
    [-0.0, 0.0, -0.0],
    [1e308, -1e308, 0.0],  # a shift beyond float64: that action gets no mass
]


@pytest.mark.parametrize("temperature", [1.0, 0.3])
def test_logit_steps_agree_with_the_full_path(temperature):
    def env() -> SurrogateLogitEnv:
        return SurrogateLogitEnv(Arms(3), temperature=temperature)

    fast = _steps(env(), [np.asarray(a) for a in LOGIT_ACTIONS])
    full = _steps(env(), [list(a) for a in LOGIT_ACTIONS])
    _assert_same(fast, full)
    assert fast[3][1][1] == 0.0


@pytest.mark.parametrize("make", [SurrogateProbabilityEnv, SurrogateLogitEnv])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_a_non_finite_entry_raises_the_same_error_as_before(make, bad, dtype):
    env = make(Arms(3))
    env.reset(seed=0)
    action = np.array([0.5, bad, 0.5], dtype)
    with pytest.raises(ValueError) as error:
        env.step(action)
    assert str(error.value) == f"surrogate action must be finite, received {action!r}"


@pytest.mark.parametrize("make", [SurrogateProbabilityEnv, SurrogateLogitEnv])
def test_a_wrong_shape_still_names_the_shape(make):
    env = make(Arms(3))
    env.reset(seed=0)
    action = np.array([0.5, 0.5], np.float32)
    with pytest.raises(ValueError, match=r"must have shape \(3,\), received .* of shape \(2,\)"):
        env.step(action)


def test_vector_task_actions_of_one_step_are_not_changed_by_the_next():
    envs = SurrogateProbabilityVectorEnv(gym.make_vec("CartPole-v1", num_envs=3))
    envs.reset(seed=0)
    first = envs.step(np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]]))[-1]["task_action"]
    kept = first.copy()
    envs.step(np.array([[0.0, 1.0], [1.0, 0.0], [0.0, 1.0]]))
    np.testing.assert_array_equal(first, kept)
    assert first.dtype == np.int64
    envs.close()


def _random_rows(count: int, n: int, seed: int) -> np.ndarray:
    rows = np.random.default_rng(seed).dirichlet(np.ones(n), size=count).astype(np.float32)
    rows[1] = 0.0
    rows[1, -1] = 1.0  # one-hot: zero-probability actions are never drawn
    rows[2, 0] = -0.0
    return rows


@pytest.mark.parametrize("sampling", ["sample", "greedy"])
@pytest.mark.parametrize("n", [2, 18])
def test_small_batches_drawn_row_by_row_match_one_numpy_pass(sampling, n):
    # 40 rows in one call take the NumPy pass; 5 calls of 8 rows go row by row.
    rows = _random_rows(40, n, seed=n)
    layout = ActionLayout.from_space(gym.spaces.Discrete(n, start=3))
    whole = ActionSampler(layout, SimplexNormalization(), sampling, seed=11)
    parts = ActionSampler(layout, SimplexNormalization(), sampling, seed=11)
    tasks, probs = whole.draw_batch(rows)
    drawn = [parts.draw_batch(rows[i : i + 8]) for i in range(0, 40, 8)]
    part_tasks = np.concatenate([t for t, _ in drawn])
    part_probs = np.concatenate([p for _, p in drawn])
    np.testing.assert_array_equal(part_tasks, tasks)
    assert part_tasks.dtype == tasks.dtype == np.int64
    assert np.ascontiguousarray(part_probs).tobytes() == np.ascontiguousarray(probs).tobytes()
    assert tasks[1] == 3 + n - 1
    # The sampling streams are at the same point afterwards.
    np.testing.assert_array_equal(whole.draw_batch(rows[:3])[0], parts.draw_batch(rows[:3])[0])


def test_a_small_batch_with_a_row_off_the_fast_path_is_sampled_as_one_batch():
    rows = _random_rows(6, 3, seed=0)
    rows[4] = [0.5, -0.25, 0.5]  # negative: clipped, on the NumPy pass
    layout = ActionLayout.from_space(gym.spaces.Discrete(3))
    small = ActionSampler(layout, SimplexNormalization(), seed=5)
    reference = ActionSampler(layout, SimplexNormalization(), seed=5)
    tasks, probs = small.draw_batch(rows)
    expected = reference.draw_batch(np.concatenate([rows] * 3))  # 18 rows: the NumPy pass
    np.testing.assert_array_equal(tasks, expected[0][:6])
    assert np.ascontiguousarray(probs).tobytes() == np.ascontiguousarray(expected[1][:6]).tobytes()
    np.testing.assert_array_equal(probs[4], [0.5, 0.0, 0.5])


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_a_small_batch_with_a_bad_row_raises_as_before(bad):
    rows = _random_rows(4, 3, seed=0)
    rows[2, 1] = bad
    sampler = ActionSampler(ActionLayout.from_space(gym.spaces.Discrete(3)), SimplexNormalization())
    with pytest.raises(ValueError) as error:
        sampler.draw_batch(rows)
    assert str(error.value) == f"surrogate action must be finite, received {rows!r}"


class MaskedArms(Arms):
    """``Arms`` that reports ``info["action_mask"]`` from a fixed cycle of masks."""

    def __init__(self, n: int, masks: list[Any]) -> None:
        super().__init__(n)
        self._masks = masks
        self._t = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, _ = super().reset(seed=seed)
        self._t = 0
        return obs, {"action_mask": self._masks[0]}

    def step(self, action: int):
        obs, reward, terminated, truncated, _ = super().step(action)
        self._t += 1
        return obs, reward, terminated, truncated, {"action_mask": self._masks[self._t % 3]}


MASKS = [
    np.array([1, 0, 1, 1], np.int8),
    np.array([True, True, False, False]),
    np.array([0.0, 0.0, 0.0, 1.0]),
]


@pytest.mark.parametrize("sampling", ["sample", "greedy"])
def test_masked_steps_agree_with_the_full_path(sampling):
    actions = [[0.1, 0.2, 0.3, 0.4], [0.0, 0.0, 1.0, 0.0], [0.4, 0.3, 0.2, 0.1]] * 4

    def env() -> SurrogateProbabilityEnv:
        return SurrogateProbabilityEnv(MaskedArms(4, MASKS), sampling=sampling)

    fast = _steps(env(), [np.asarray(a, np.float32) for a in actions])
    full = _steps(env(), [np.asarray(a, np.float32).tolist() for a in actions])
    _assert_same(fast, full)
    # Masked actions get no mass; allowed ones without mass share it evenly.
    np.testing.assert_array_equal(fast[1][1], [0.5, 0.5, 0.0, 0.0])
    assert all(probs[1] == 0.0 for _, probs in fast[::3])
    assert all(action == 2 for action, _ in fast[2::3])  # start -1: the only allowed is 3rd


@pytest.mark.parametrize(
    ("mask", "message"),
    [
        (np.array([1.0, np.nan, 1.0, 1.0]), "must hold 0 or 1 (1: allowed) in every entry"),
        (np.array([0, 0, 0, 0]), "allows no action in component 0"),
        (np.array([1, 1, 1]), "must have shape (4,) (one entry per action)"),
    ],
)
def test_a_bad_mask_raises_the_same_error_whatever_carries_the_action(mask, message):
    errors = []
    for action in (np.array([0.25] * 4, np.float32), [0.25] * 4):
        env = SurrogateProbabilityEnv(MaskedArms(4, [mask] * 3))
        env.reset(seed=0)
        with pytest.raises(ValueError) as error:
            env.step(action)
        errors.append(str(error.value))
    assert errors[0] == errors[1]
    assert message in errors[0]
