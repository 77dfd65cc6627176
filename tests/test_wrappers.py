"""SurrogateProbabilityEnv and SurrogateLogitEnv: the single-env contract."""

import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import saei
from saei import SurrogateLogitEnv, SurrogateProbabilityEnv
from saei.vector import SurrogateLogitVectorEnv
from tests.helpers import ALPHA, TAXI_ID, GridMultiDiscreteEnv, chi_square_pvalue

CHECKED_ENVS = ["CartPole-v1", "Acrobot-v1", TAXI_ID, "FrozenLake-v1"]


def make_task(env_id):
    return GridMultiDiscreteEnv() if env_id == "multidiscrete" else gym.make(env_id)


@pytest.mark.parametrize("env_id", [*CHECKED_ENVS, "multidiscrete"])
@pytest.mark.parametrize("normalization", ["sum", "project"])
def test_gymnasium_check_env_passes(env_id, normalization):
    env = SurrogateProbabilityEnv(make_task(env_id), normalization=normalization)
    wrapped_warnings = checker_warnings(env)
    # The wrapper adds no warning of its own but the advice of a [-1, 1] action
    # box and the note that a wrapped env is checked.
    expected = ("symmetric and normalized", "different from the unwrapped version")
    new = wrapped_warnings - checker_warnings(make_task(env_id).unwrapped)
    assert {w for w in new if not any(e in w for e in expected)} == set()


def checker_warnings(env):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    return {str(w.message) for w in caught}


def test_check_env_passes_on_the_logit_wrapper():
    check_env(SurrogateLogitEnv(gym.make("CartPole-v1")), skip_render_check=True)


def test_strict_mode_rejects_the_checkers_random_box_samples():
    env = SurrogateProbabilityEnv(gym.make("CartPole-v1"), normalization="strict")
    with pytest.raises(ValueError, match="normalization='strict' expects a probability vector"):
        check_env(env, skip_render_check=True)


@pytest.mark.parametrize("env_id", ["CartPole-v1", TAXI_ID, "multidiscrete"])
def test_stable_baselines3_check_env_passes(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # SB3 advises a symmetric [-1, 1] box
        sb3_check_env(SurrogateProbabilityEnv(make_task(env_id)))


def test_action_spaces():
    assert SurrogateProbabilityEnv(gym.make("CartPole-v1")).action_space == gym.spaces.Box(
        0.0, 1.0, (2,), np.float32
    )
    env = SurrogateProbabilityEnv(GridMultiDiscreteEnv())
    assert env.action_space == gym.spaces.Box(0.0, 1.0, (5,), np.float32)
    logits = SurrogateLogitEnv(gym.make("Acrobot-v1"), bound=3.0)
    assert logits.action_space == gym.spaces.Box(-3.0, 3.0, (3,), np.float32)


@pytest.mark.parametrize(
    "env", [gym.make("MountainCarContinuous-v0"), gym.make("CartPole-v1", render_mode=None)]
)
def test_non_discrete_spaces_raise_type_error_naming_the_space(env):
    if isinstance(env.action_space, gym.spaces.Discrete):
        env = SurrogateProbabilityEnv(env)  # wrapping twice: the inner space is a Box now
    with pytest.raises(TypeError, match="Discrete or MultiDiscrete action space, received Box"):
        SurrogateProbabilityEnv(env)
    with pytest.raises(TypeError, match="received Box"):
        SurrogateLogitEnv(env)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"normalization": "softmax"}, ValueError, "normalization must be one of"),
        ({"sampling": "argmax"}, ValueError, "sampling must be one of .*received 'argmax'"),
        ({"respect_action_mask": "yes"}, TypeError, "respect_action_mask must be a bool"),
    ],
)
def test_bad_options_are_refused(kwargs, error, match):
    with pytest.raises(error, match=match):
        SurrogateProbabilityEnv(gym.make("CartPole-v1"), **kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"temperature": 0}, "temperature must be a positive finite float, received 0"),
        ({"bound": -1.0}, "bound must be a positive finite float, received -1.0"),
        ({"bound": float("inf")}, "bound must be a positive finite float, received inf"),
    ],
)
def test_bad_logit_options_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SurrogateLogitEnv(gym.make("CartPole-v1"), **kwargs)


@pytest.mark.parametrize("bound", [1e-50, 1e-39, 1e39, 2.0**128])
@pytest.mark.parametrize("vectorised", [False, True], ids=["single", "vector"])
def test_bounds_that_float32_cannot_hold_are_refused(bound, vectorised):
    # float32 makes 1e-50 zero, Box(-0.0, 0.0), and 1e39 infinite
    match = (
        r"bound must be a positive finite float within float32's normal range "
        r"\[1.1754944e-38, 3.4028235e\+38\] \(the action box is float32\), received "
        + re.escape(repr(bound))
    )
    with pytest.raises(ValueError, match=match):
        if vectorised:
            SurrogateLogitVectorEnv(gym.make_vec("CartPole-v1", num_envs=2), bound=bound)
        else:
            SurrogateLogitEnv(gym.make("CartPole-v1"), bound=bound)


@pytest.mark.parametrize("bound", [1.2e-38, 3.4e38])
def test_bounds_at_the_ends_of_float32s_range_are_kept(bound):
    env = SurrogateLogitEnv(gym.make("CartPole-v1"), bound=bound)
    assert env.action_space == gym.spaces.Box(-bound, bound, (2,), np.float32)
    assert 0.0 < env.action_space.high[0] < np.inf


def test_every_step_reports_the_task_action_and_the_probabilities():
    env = SurrogateProbabilityEnv(gym.make("FrozenLake-v1"))
    env.reset(seed=0)
    for action in ([0.0, 2.0, 2.0, 0.0], np.float32([1, 0, 0, 0]), (0, 0, 0, 0)):
        *_, info = env.step(action)
        probs = normalize_like_the_docs(np.asarray(action, np.float64))
        np.testing.assert_allclose(info["action_probs"], probs)
        assert info["action_probs"].dtype == np.float64
        assert info["task_action"] in np.flatnonzero(probs)
        assert isinstance(info["task_action"], int)


def normalize_like_the_docs(x):
    positive = np.maximum(x, 0)
    return positive / positive.sum() if positive.sum() > 0 else np.full(x.size, 1 / x.size)


def test_discrete_start_is_respected():
    task = gym.make("CartPole-v1")
    task.action_space = gym.spaces.Discrete(2, start=0)
    env = SurrogateProbabilityEnv(GridMultiDiscreteEnv())
    env.reset(seed=0)
    *_, info = env.step(np.array([1.0, 0, 0, 0, 1]))
    np.testing.assert_array_equal(info["task_action"], [-1, 1])
    assert info["task_action"].dtype == env.env.action_space.dtype


def test_reset_with_a_seed_reproduces_the_whole_trajectory():
    env = SurrogateProbabilityEnv(gym.make("CartPole-v1"))

    def rollout(seed):
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for _ in range(30):
            obs, reward, terminated, truncated, info = env.step(np.array([0.5, 0.5]))
            out.append((obs, info["task_action"]))
            if terminated or truncated:
                break
        return out

    first, second = rollout(3), rollout(3)
    assert len(first) == len(second)
    for a, b in zip(first[1:], second[1:], strict=True):
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1] == b[1]
    different = [t for _, t in rollout(4)[1:]]
    assert different != [t for _, t in first[1:]]


def test_reset_without_a_seed_keeps_the_sampling_stream_going():
    env = SurrogateProbabilityEnv(gym.make("FrozenLake-v1", is_slippery=False))
    env.reset(seed=0)
    first = [env.step(np.full(4, 0.25))[-1]["task_action"] for _ in range(3)]
    env.reset()
    after = [env.step(np.full(4, 0.25))[-1]["task_action"] for _ in range(40)]
    env.reset(seed=0)
    assert [env.step(np.full(4, 0.25))[-1]["task_action"] for _ in range(3)] == first
    assert after[:3] != first or after[3:] != after[:-3]


def test_the_inner_envs_random_stream_is_bit_identical_to_running_it_unwrapped():
    wrapped = SurrogateProbabilityEnv(GridMultiDiscreteEnv())
    raw = GridMultiDiscreteEnv()
    wrapped.reset(seed=11)
    raw.reset(seed=11)
    for _ in range(19):
        _, reward, *_, info = wrapped.step(np.array([0.2, 0.3, 0.5, 0.5, 0.5]))
        _, raw_reward, *_ = raw.step(info["task_action"])
        assert reward == raw_reward
    assert wrapped.unwrapped.np_random.bit_generator.state == raw.np_random.bit_generator.state


def test_sampled_frequencies_match_action_probs():
    env = SurrogateProbabilityEnv(gym.make("Acrobot-v1"))
    env.reset(seed=2024)
    action = np.array([0.2, 0.5, 0.3], dtype=np.float32)
    counts = np.zeros(3, dtype=np.int64)
    for _ in range(6000):
        _, _, terminated, truncated, info = env.step(action)
        counts[info["task_action"]] += 1
        if terminated or truncated:
            env.reset()
    assert chi_square_pvalue(counts, info["action_probs"]) > ALPHA


def test_greedy_sampling_takes_the_argmax():
    env = SurrogateProbabilityEnv(gym.make("FrozenLake-v1"), sampling="greedy")
    env.reset(seed=0)
    assert env.step(np.array([0.1, 0.2, 0.6, 0.1]))[-1]["task_action"] == 2
    assert env.action(np.array([0.7, 0.1, 0.1, 0.1])) == 0


def test_taxi_action_masks_are_respected():
    env = SurrogateProbabilityEnv(gym.make(TAXI_ID))
    _, info = env.reset(seed=0)
    for _ in range(300):
        mask = info["action_mask"]
        _, _, terminated, truncated, info_next = env.step(np.ones(6))
        assert mask[info_next["task_action"]] == 1
        np.testing.assert_allclose(info_next["action_probs"], mask / mask.sum())
        info = info_next
        if terminated or truncated:
            _, info = env.reset()


def test_taxi_masked_mass_falls_back_to_uniform_over_allowed_actions():
    env = SurrogateProbabilityEnv(gym.make(TAXI_ID))
    _, info = env.reset(seed=0)
    mask = info["action_mask"]
    only_masked = (mask == 0).astype(np.float64)  # all mass on illegal actions
    *_, info = env.step(only_masked)
    np.testing.assert_allclose(info["action_probs"], mask / mask.sum())


def test_masks_can_be_ignored():
    env = SurrogateProbabilityEnv(gym.make(TAXI_ID), respect_action_mask=False)
    _, info = env.reset(seed=0)
    illegal = int(np.flatnonzero(info["action_mask"] == 0)[0])
    action = np.eye(6)[illegal]
    assert env.step(action)[-1]["task_action"] == illegal


class StepCounter(gym.Wrapper):
    """Counts how often the task env is stepped."""

    def __init__(self, env):
        super().__init__(env)
        self.steps = 0

    def step(self, action):
        self.steps += 1
        return self.env.step(action)


finite_actions = hnp.arrays(
    np.float64, 4, elements=st.floats(-1e308, 1e308, allow_nan=False, allow_infinity=False)
)


@given(finite_actions, st.sampled_from(["sum", "project"]))
def test_any_finite_input_gives_a_valid_action_of_positive_probability(action, normalization):
    env = SurrogateProbabilityEnv(
        gym.make("FrozenLake-v1", is_slippery=False), normalization=normalization
    )
    env.reset(seed=0)
    *_, info = env.step(action)
    assert env.env.action_space.contains(info["task_action"])
    assert info["action_probs"][info["task_action"]] > 0.0
    np.testing.assert_allclose(info["action_probs"].sum(), 1.0)


bad_actions = st.one_of(
    hnp.arrays(np.float64, 4, elements=st.floats(allow_nan=True, allow_infinity=True)).filter(
        lambda a: not np.isfinite(a).all()
    ),
    hnp.arrays(np.float64, st.integers(0, 8).filter(lambda n: n != 4)),
    hnp.arrays(np.float64, (2, 4)),
    st.lists(st.text(max_size=3), min_size=4, max_size=4),
    st.just([[0.5], [0.5, 0.5], [1.0], [1.0]]),
)


@given(bad_actions)
def test_non_finite_or_misshaped_input_raises_and_leaves_the_task_untouched(action):
    counter = StepCounter(gym.make("FrozenLake-v1"))
    env = SurrogateProbabilityEnv(counter)
    env.reset(seed=0)
    state = counter.unwrapped.s
    rng_state = counter.unwrapped.np_random.bit_generator.state
    with pytest.raises(ValueError, match="surrogate action must"):
        env.step(action)
    assert counter.steps == 0
    assert counter.unwrapped.s == state
    assert counter.unwrapped.np_random.bit_generator.state == rng_state


def test_logit_wrapper_samples_from_the_tempered_softmax():
    env = SurrogateLogitEnv(gym.make("Acrobot-v1"), temperature=2.0)
    env.reset(seed=0)
    logits = np.array([0.0, 2.0, 4.0], dtype=np.float32)
    *_, info = env.step(logits)
    expected = np.exp(logits / 2.0) / np.exp(logits / 2.0).sum()
    np.testing.assert_allclose(info["action_probs"], expected, rtol=1e-6)
    with pytest.raises(ValueError, match="must be finite"):
        env.step(np.array([0.0, np.inf, 0.0]))


def test_spec_round_trips_through_json():
    env = SurrogateProbabilityEnv(gym.make("CartPole-v1"), normalization="project")
    spec = gym.envs.registration.EnvSpec.from_json(env.spec.to_json())
    remade = gym.make(spec)
    assert isinstance(remade, SurrogateProbabilityEnv)
    assert remade.normalization == "project"
    assert remade.spec == env.spec


def test_the_package_exposes_the_public_names():
    for name in ("SurrogateProbabilityEnv", "SurrogateLogitEnv", "TaskPolicy", "make", "make_vec"):
        assert hasattr(saei, name)
