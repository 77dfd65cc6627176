"""Composite action spaces: the layout, the sampled leaves, masks and the wrappers around them."""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import saei
from saei import SurrogateLogitEnv, SurrogateProbabilityEnv, TaskPolicy
from saei.composite import CompositeLayout, CompositeSampler
from saei.simplex import SimplexNormalization
from saei.testing import composite_spaces
from saei.vector import SurrogateLogitVectorEnv, SurrogateProbabilityVectorEnv
from tests.helpers import ALPHA, SpaceEnv, chi_square_pvalue, small_expected_pvalue

HYBRID = spaces.Tuple([spaces.Discrete(3), spaces.Box(-1.0, 1.0, (3,), np.float32)])
NESTED = spaces.Tuple(
    [
        spaces.Discrete(3, start=-1),
        spaces.Dict({"grid": spaces.MultiDiscrete([2, 3]), "bits": spaces.MultiBinary(2)}),
        spaces.Box(-2.0, 2.0, (1,), np.float32),
    ]
)
# entries: discrete 0:3, bits 3:5 (the Dict's keys are sorted), grid 5:10, box 10
NESTED_ACTION = np.array([0.2, 0.5, 0.3, 0.8, 0.1, 0.6, 0.4, 0.1, 0.2, 0.7, 1.5])
SPACES = {
    "hybrid": HYBRID,
    "nested": NESTED,
    "multibinary": spaces.MultiBinary(4),
    "dict": spaces.Dict({"press": spaces.MultiBinary((2, 2)), "speed": spaces.Box(0, 3, (2,))}),
}


def finite_actions(size: int) -> st.SearchStrategy[np.ndarray]:
    return hnp.arrays(np.float64, (size,), elements=st.floats(-3.0, 3.0))


def leaf_values(space: spaces.Space[Any], value: Any) -> list[tuple[spaces.Space[Any], Any]]:
    """(leaf space, leaf value) pairs of a nested value, in flattening order."""
    if isinstance(space, spaces.Tuple):
        return [
            pair for sub, v in zip(space.spaces, value, strict=True) for pair in leaf_values(sub, v)
        ]
    if isinstance(space, spaces.Dict):
        assert list(value) == list(space.spaces)
        return [pair for key, sub in space.spaces.items() for pair in leaf_values(sub, value[key])]
    return [(space, value)]


def sub_env(value: Any, index: int) -> Any:
    """Entry ``index`` of a batched nested value (``None`` leaves stay ``None``)."""
    if isinstance(value, tuple):
        return tuple(sub_env(v, index) for v in value)
    if isinstance(value, dict):
        return {k: sub_env(v, index) for k, v in value.items()}
    return None if value is None else value[index]


# --- the layout ---


@given(composite_spaces(), st.data())
def test_the_layout_follows_gymnasiums_flattening_order_and_round_trips(space, data):
    layout = CompositeLayout.from_space(space)
    assert layout.size == spaces.flatdim(space)
    assert [leaf.start for leaf in layout.leaves[1:]] == [leaf.stop for leaf in layout.leaves[:-1]]
    flat_space = layout.surrogate_space()
    assert flat_space.shape == (layout.size,) and flat_space.dtype == np.float32
    assert flat_space == spaces.flatten_space(layout.structured_space())
    task_action = space.sample()
    one_hot = layout.one_hot(task_action)
    np.testing.assert_array_equal(one_hot, spaces.flatten(space, task_action))
    for leaf, (leaf_space, value) in zip(
        layout.leaves, leaf_values(space, task_action), strict=True
    ):
        assert leaf.space is leaf_space
        np.testing.assert_array_equal(one_hot[leaf.slice], spaces.flatten(leaf_space, value))
    flat = data.draw(finite_actions(layout.size)).astype(np.float32)
    np.testing.assert_array_equal(layout.flatten(layout.unflatten(flat)), flat)
    structured = layout.structured_space(-3.0, 3.0).sample()
    assert leaf_values(layout.structured_space(), layout.unflatten(layout.flatten(structured)))
    again = layout.unflatten(layout.flatten(structured))
    for (_, a), (_, b) in zip(
        leaf_values(space, structured), leaf_values(space, again), strict=True
    ):
        np.testing.assert_array_equal(a, b)


def test_the_worked_example_of_the_docs():
    layout = CompositeLayout.from_space(NESTED)
    assert [(leaf.path, leaf.start, leaf.stop) for leaf in layout.leaves] == [
        ((0,), 0, 3),
        ((1, "bits"), 3, 5),
        ((1, "grid"), 5, 10),
        ((2,), 10, 11),
    ]
    assert layout.leaf(1, "grid").space == spaces.MultiDiscrete([2, 3])
    np.testing.assert_array_equal(layout.discrete_entries, [True] * 10 + [False])
    assert layout.surrogate_space() == spaces.Box(
        np.r_[np.zeros(10), -2.0].astype(np.float32),
        np.r_[np.ones(10), 2.0].astype(np.float32),
    )
    structured = layout.unflatten(NESTED_ACTION)
    np.testing.assert_allclose(structured[1]["grid"], NESTED_ACTION[5:10])
    np.testing.assert_allclose(structured[2], [1.5])


def test_layout_errors_say_what_was_received():
    with pytest.raises(TypeError, match=r"received Tuple\(Box.*at least one discrete leaf"):
        CompositeLayout.from_space(spaces.Tuple([spaces.Box(0, 1)]))
    with pytest.raises(TypeError, match=r"received Text\(.*at path \(1, 'name'\)"):
        CompositeLayout.from_space(
            spaces.Tuple([spaces.Discrete(2), spaces.Dict({"name": spaces.Text(3)})])
        )
    layout = CompositeLayout.from_space(HYBRID)
    with pytest.raises(
        KeyError, match=r"no leaf at path \(2,\); the leaves are at \[\(0,\), \(1,\)\]"
    ):
        layout.leaf(2)
    with pytest.raises(ValueError, match=r"must have shape \(6,\), received \[0.5\]"):
        layout.unflatten([0.5])
    with pytest.raises(ValueError, match=r"task action \(3, .*\) is not an action of Tuple"):
        layout.one_hot((3, np.zeros(3, np.float32)))


# --- sampling every leaf ---


@given(composite_spaces(), st.data())
def test_task_actions_are_in_the_space_with_box_leaves_clipped(space, data):
    env = SurrogateProbabilityEnv(SpaceEnv(space))
    env.reset(seed=data.draw(st.integers(0, 2**16)))
    action = data.draw(finite_actions(env.layout.size))
    info = env.step(action)[-1]
    assert space.contains(info["task_action"])
    pairs = zip(env.layout.leaves, leaf_values(space, info["task_action"]), strict=True)
    probs = zip(env.layout.leaves, leaf_values(space, info["action_probs"]), strict=False)
    for leaf, (_, value) in pairs:
        if isinstance(leaf.space, spaces.Box):
            expected = np.clip(action[leaf.slice], leaf.space.low.ravel(), leaf.space.high.ravel())
            if np.issubdtype(leaf.space.dtype, np.integer):
                expected = np.rint(expected)
            np.testing.assert_array_equal(np.ravel(value), expected.astype(leaf.space.dtype))
    for leaf, (_, p) in probs:
        if leaf.is_discrete:
            assert p.dtype == np.float64 and np.all((p >= 0) & (p <= 1))
        if isinstance(leaf.space, spaces.Discrete):
            assert p.shape == (leaf.space.n,) and np.isclose(p.sum(), 1.0)
        elif isinstance(leaf.space, spaces.MultiBinary):
            np.testing.assert_allclose(np.ravel(p), np.clip(action[leaf.slice], 0.0, 1.0))
        else:
            assert p is None or p.shape == (leaf.stop - leaf.start,)


def test_sampled_leaves_match_their_probabilities_and_are_independent():
    env = SurrogateProbabilityEnv(SpaceEnv(NESTED))
    env.reset(seed=3)
    steps = 6000
    draws = []
    for t in range(steps):
        info = env.step(NESTED_ACTION)[-1]
        draws.append(info["task_action"])
        if t % 10 == 9:
            env.reset()
    p = NESTED_ACTION
    choice = np.array([d[0] for d in draws]) + 1
    bits = np.array([d[1]["bits"] for d in draws])
    grid = np.array([d[1]["grid"] for d in draws])
    assert chi_square_pvalue(np.bincount(choice, minlength=3), p[0:3]) > ALPHA
    for bit in range(2):
        q = p[3 + bit]
        assert (
            chi_square_pvalue(np.bincount(bits[:, bit], minlength=2), np.array([1 - q, q])) > ALPHA
        )
    assert chi_square_pvalue(np.bincount(grid[:, 0], minlength=2), p[5:7]) > ALPHA
    assert chi_square_pvalue(np.bincount(grid[:, 1], minlength=3), p[7:10] / p[7:10].sum()) > ALPHA
    # the joint draw of the choice and the first bit is the product of their distributions
    joint = np.bincount(choice * 2 + bits[:, 0], minlength=6)
    product = np.outer(p[0:3], [1 - p[3], p[3]]).ravel()
    assert chi_square_pvalue(joint, product) > ALPHA
    assert all(d[2][0] == 1.5 for d in draws)


#: Per-block significance of the property below: at most 20 spaces of at most
#: about 30 blocks each, so a correct sampler fails a run with probability < 1e-3.
PROPERTY_ALPHA = 1e-6


@settings(max_examples=20)
@given(composite_spaces(max_leaves=4), st.data())
def test_every_sampled_leaf_follows_its_probabilities(space, data):
    layout = CompositeLayout.from_space(space)
    sampler = CompositeSampler(layout, SimplexNormalization(), seed=data.draw(st.integers(0, 99)))
    action = data.draw(hnp.arrays(np.float64, (layout.size,), elements=st.floats(0.0, 1.0)))
    draws = 2000
    task_actions, probs = sampler.draw_batch(np.tile(action, (draws, 1)))
    for (leaf, values), (_, p) in zip(
        leaf_values(space, task_actions), leaf_values(space, probs), strict=True
    ):
        if isinstance(leaf, spaces.Box):
            continue
        p = np.asarray(p[0])
        if isinstance(leaf, spaces.MultiBinary):
            ones = np.reshape(values, (draws, -1)).sum(axis=0)
            blocks = [
                (np.array([draws - k, k]), np.array([1 - q, q]))
                for k, q in zip(ones, p.ravel(), strict=True)
            ]
        else:
            sizes = (
                [int(leaf.n)] if isinstance(leaf, spaces.Discrete) else leaf.nvec.ravel().tolist()
            )
            index = np.reshape(values, (draws, -1)) - np.reshape(leaf.start, -1)
            offsets = np.r_[0, np.cumsum(sizes)]
            blocks = [
                (np.bincount(index[:, b], minlength=n), p[offsets[b] : offsets[b + 1]])
                for b, n in enumerate(sizes)
            ]
        for counts, block_probs in blocks:
            assert counts[block_probs == 0].sum() == 0
            assert small_expected_pvalue(counts, block_probs) > PROPERTY_ALPHA


def test_greedy_takes_the_most_likely_value_of_every_leaf():
    env = SurrogateProbabilityEnv(SpaceEnv(NESTED), sampling="greedy")
    env.reset(seed=0)
    info = env.step(NESTED_ACTION)[-1]
    choice, parts, box = info["task_action"]
    assert choice == 0  # index 1 of Discrete(3, start=-1)
    np.testing.assert_array_equal(parts["bits"], [1, 0])
    np.testing.assert_array_equal(parts["grid"], [0, 2])
    np.testing.assert_array_equal(box, np.array([1.5], np.float32))
    probs = info["action_probs"]
    np.testing.assert_allclose(probs[1]["grid"], [0.6, 0.4, 0.1, 0.2, 0.7])
    assert probs[2] is None


def test_the_logit_wrapper_uses_a_softmax_per_block_and_a_sigmoid_per_bit():
    env = SurrogateLogitEnv(SpaceEnv(NESTED), temperature=2.0, bound=4.0)
    assert env.action_space == spaces.Box(
        np.r_[np.full(10, -4.0), -2.0].astype(np.float32),
        np.r_[np.full(10, 4.0), 2.0].astype(np.float32),
    )
    env.reset(seed=0)
    logits = np.array([0.0, 2.0, 4.0, 1.0, -3.0, 0.0, 0.0, 1.0, 1.0, 1.0, -5.0])
    info = env.step(logits)[-1]
    weights = np.exp(logits[0:3] / 2.0)
    np.testing.assert_allclose(info["action_probs"][0], weights / weights.sum())
    np.testing.assert_allclose(info["action_probs"][1]["bits"], 1 / (1 + np.exp(-logits[3:5] / 2)))
    np.testing.assert_allclose(info["action_probs"][1]["grid"], [0.5, 0.5, 1 / 3, 1 / 3, 1 / 3])
    np.testing.assert_array_equal(info["task_action"][2], np.array([-2.0], np.float32))


def test_integer_box_leaves_are_rounded_then_clipped():
    space = spaces.Tuple([spaces.Discrete(2), spaces.Box(-3, 3, (3,), np.int64)])
    env = SurrogateProbabilityEnv(SpaceEnv(space))
    env.reset(seed=0)
    task_action = env.step(np.array([1.0, 0.0, 1.6, -2.4, 7.0]))[-1]["task_action"]
    np.testing.assert_array_equal(task_action[1], [2, -2, 3])
    assert task_action[1].dtype == np.int64


INT64, FLOAT32, FLOAT16 = np.iinfo(np.int64), np.finfo(np.float32), np.finfo(np.float16)
#: Box leaves whose dtype cannot hold every finite surrogate value: (leaf, action, task values).
NARROW_BOX_LEAVES = {
    "int64 full range": (
        spaces.Box(INT64.min, INT64.max, (2,), np.int64),
        [1e30, -1e30],
        [INT64.max, INT64.min],
    ),
    "int64 bound float64 rounds up": (
        spaces.Box(0, 2**60 - 1, (1,), np.int64),
        [1e30],
        [2**60 - 1],
    ),
    "uint8": (spaces.Box(0, 255, (2,), np.uint8), [1e30, -1e30], [255, 0]),
    "unbounded float32": (
        spaces.Box(-np.inf, np.inf, (2,), np.float32),
        [1e300, -1e300],
        [FLOAT32.max, -FLOAT32.max],
    ),
    "unbounded float16": (
        spaces.Box(-np.inf, np.inf, (2,), np.float16),
        [1e10, -1e10],
        [FLOAT16.max, -FLOAT16.max],
    ),
}


@pytest.mark.parametrize("name", NARROW_BOX_LEAVES)
def test_box_leaves_are_clipped_to_their_dtypes_finite_range_never_inf_or_sign_flipped(name):
    leaf, values, expected = NARROW_BOX_LEAVES[name]
    space = spaces.Tuple([spaces.Discrete(2), leaf])
    action = np.array([1.0, 0.0, *values])
    env = SurrogateProbabilityEnv(SpaceEnv(space))
    env.reset(seed=0)
    sent = env.step(action)[-1]["task_action"][1]
    batch = CompositeSampler(env.layout, SimplexNormalization()).draw_batch(np.stack([action] * 2))
    for task_values in (sent, *batch[0][1]):
        assert task_values.dtype == leaf.dtype and leaf.contains(task_values)
        assert np.isfinite(task_values).all()
        np.testing.assert_array_equal(task_values, np.array(expected, leaf.dtype))


def test_float64_box_bounds_beyond_float32_are_clipped_in_the_surrogate_space_only():
    leaf = spaces.Box(-1e300, 1e300, (2,), np.float64)
    env = SurrogateProbabilityEnv(SpaceEnv(spaces.Tuple([spaces.Discrete(2), leaf])))
    assert env.action_space == spaces.Box(
        np.array([0, 0, -FLOAT32.max, -FLOAT32.max], np.float32),
        np.array([1, 1, FLOAT32.max, FLOAT32.max], np.float32),
    )
    assert env.action_space.is_bounded()
    env.reset(seed=0)
    sent = env.step(np.array([1.0, 0.0, 1e300, -5e300]))[-1]["task_action"][1]
    np.testing.assert_array_equal(sent, [1e300, -1e300])  # the task's own bounds
    unbounded = SurrogateProbabilityEnv(
        SpaceEnv(spaces.Tuple([spaces.Discrete(2), spaces.Box(-np.inf, np.inf, (1,))]))
    )
    assert not unbounded.action_space.is_bounded()  # infinite bounds stay infinite


def test_strict_normalization_refuses_bernoulli_parameters_outside_0_1():
    env = SurrogateProbabilityEnv(SpaceEnv(spaces.MultiBinary(2)), normalization="strict")
    env.reset(seed=0)
    env.step(np.array([0.0, 1.0]))
    with pytest.raises(ValueError, match="normalization='strict' expects a probability vector"):
        env.step(np.array([0.5, 1.5]))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("entry", [0, 4, 10])  # a Discrete, a MultiBinary and a Box entry
def test_non_finite_values_anywhere_raise_naming_them_and_nothing_is_stepped(bad, entry):
    task = SpaceEnv(NESTED)
    env = SurrogateProbabilityEnv(task)
    env.reset(seed=0)
    action = NESTED_ACTION.copy()
    action[entry] = bad
    with pytest.raises(ValueError, match=rf"surrogate action must be finite, received .*{bad}"):
        env.step(action)
    with pytest.raises(ValueError, match=r"must have shape \(11,\), received"):
        env.step(NESTED_ACTION[:-1])
    assert task.actions == []


def composite_surfaces() -> dict[str, Any]:
    """Every surface that takes a composite action: steps it once, returns the task's steps."""

    def single(wrapper: Any, **options: Any) -> Any:
        def act(action: Any) -> int:
            task = SpaceEnv(NESTED)
            env = wrapper(task, **options)
            env.reset(seed=0)
            try:
                env.step(action)
            finally:
                steps = len(task.actions)
            return steps

        return act

    def vector(wrapper: Any) -> Any:
        def act(action: Any) -> int:
            envs = gym.vector.SyncVectorEnv([lambda: SpaceEnv(NESTED)])
            env = wrapper(envs)
            env.reset(seed=0)
            batch = action[None] if isinstance(action, np.ndarray) else [action]
            try:
                env.step(batch)
            finally:
                steps = len(envs.envs[0].actions)
                env.close()
            return steps

        return act

    def policy(env: gym.Env) -> Any:
        def act(action: Any) -> int:
            TaskPolicy(lambda obs: action, env=env)(np.zeros(1))
            return 0

        return act

    return {
        "sum": single(SurrogateProbabilityEnv),
        "project": single(SurrogateProbabilityEnv, normalization="project"),
        "strict": single(SurrogateProbabilityEnv, normalization="strict"),
        "logit": single(SurrogateLogitEnv),
        "vector-sum": vector(SurrogateProbabilityVectorEnv),
        "vector-logit": vector(SurrogateLogitVectorEnv),
        "task-policy": policy(SurrogateProbabilityEnv(SpaceEnv(NESTED))),
        "task-policy-on-task": policy(SpaceEnv(NESTED)),
    }


COMPOSITE_SURFACES = composite_surfaces()


def with_entry(entry: int, value: Any, dtype: Any = object) -> np.ndarray:
    action = NESTED_ACTION.astype(dtype)
    action[entry] = value
    return action


def bad_composite_actions() -> dict[str, tuple[Any, str]]:
    """A bad value in a MultiBinary (3) or Box (10) entry -> what the message must say."""
    from decimal import Decimal

    import torch

    # (?s): NumPy wraps long arrays; a one-env vector env names its (1, 11) batch
    real = r"(?s)surrogate action must be a real numeric array of shape \((1, )?11,?\), received "
    return {
        "bits-none": (with_entry(3, None), real + r".*entry None of type"),
        "box-str": (with_entry(10, "x"), real + r".*entry 'x' of type str"),
        "box-decimal": (
            with_entry(10, Decimal("0.5")),
            real + r".*entry Decimal\('0.5'\) of type Decimal is not a real number",
        ),
        "bits-complex": (with_entry(4, 1j), real + r".*entry 1j of type"),
        "box-complex-list": ([*NESTED_ACTION[:10].tolist(), 1j], real + r"\[+0.2, .*1j\]"),
        "box-huge-int": (
            [*[0] * 10, 10**400],
            r"(?s)surrogate action must be finite, received \[+0, .*too large for float64",
        ),
        "torch-requires-grad": (
            torch.tensor(NESTED_ACTION, requires_grad=True),
            r"(?s)surrogate action must be a numeric array of shape .*, received \[?tensor\(.*"
            r"\(RuntimeError: Can't call numpy\(\) on Tensor that requires grad",
        ),
    }


BAD_COMPOSITE_ACTIONS = bad_composite_actions()


@pytest.mark.parametrize("surface", COMPOSITE_SURFACES)
@pytest.mark.parametrize("case", BAD_COMPOSITE_ACTIONS)
def test_non_numbers_in_binary_and_box_leaves_are_refused_and_nothing_is_stepped(surface, case):
    action, match = BAD_COMPOSITE_ACTIONS[case]
    act = COMPOSITE_SURFACES[surface]
    with pytest.raises(ValueError, match=match):
        act(action)
    try:
        steps = act(action)
    except ValueError:
        steps = 0
    assert steps == 0


@pytest.mark.skipif(
    np.finfo(np.longdouble).max <= np.finfo(np.float64).max,
    reason="np.longdouble is float64 on this platform",
)
@pytest.mark.parametrize("surface", COMPOSITE_SURFACES)
@pytest.mark.parametrize("entry", [3, 10])  # a MultiBinary and a Box entry
def test_binary_and_box_values_beyond_float64_are_refused_after_the_cast(surface, entry):
    action = with_entry(entry, np.longdouble("1e400"), np.longdouble)
    match = r"(?s)must be finite, received .*e\+400.*dtype=float\d+"
    with pytest.raises(ValueError, match=match):
        COMPOSITE_SURFACES[surface](action)


@pytest.mark.parametrize("surface", COMPOSITE_SURFACES)
def test_real_numbers_in_any_container_are_accepted_in_composite_leaves(surface):
    for action in (NESTED_ACTION.astype(object), NESTED_ACTION.tolist()):
        assert COMPOSITE_SURFACES[surface](action) in (0, 1)
    wide = NESTED_ACTION.astype(np.longdouble)
    assert COMPOSITE_SURFACES[surface](wide) in (0, 1)


# --- masks ---


@st.composite
def masks_for(draw: st.DrawFn, space: spaces.Space[Any]) -> Any:
    """A random action mask of ``space`` that leaves every block at least one action."""
    if draw(st.integers(0, 4)) == 0:
        return None
    if isinstance(space, spaces.Tuple):
        return tuple(draw(masks_for(sub)) for sub in space.spaces)
    if isinstance(space, spaces.Dict):
        keys = draw(st.lists(st.sampled_from(list(space.spaces)), unique=True))
        return {key: draw(masks_for(space.spaces[key])) for key in keys}
    if isinstance(space, spaces.Box):
        return None
    if isinstance(space, spaces.MultiBinary):
        return draw(hnp.arrays(np.int8, space.shape, elements=st.integers(0, 2)))
    sizes = [int(space.n)] if isinstance(space, spaces.Discrete) else space.nvec.ravel().tolist()
    blocks = []
    for n in sizes:
        block = draw(hnp.arrays(np.int8, (n,), elements=st.integers(0, 1)))
        block[draw(st.integers(0, n - 1))] = 1
        blocks.append(block)
    if isinstance(space, spaces.Discrete):
        return blocks[0]
    return tuple(blocks) if space.nvec.ndim == 1 and len(blocks) > 1 else np.concatenate(blocks)


def leaf_masks(space: spaces.Space[Any], mask: Any) -> list[Any]:
    """One mask (or None) per leaf, in flattening order."""
    if isinstance(space, spaces.Tuple):
        subs = [None] * len(space.spaces) if mask is None else mask
        return [m for sub, sm in zip(space.spaces, subs, strict=True) for m in leaf_masks(sub, sm)]
    if isinstance(space, spaces.Dict):
        subs = {} if mask is None else mask
        return [m for key, sub in space.spaces.items() for m in leaf_masks(sub, subs.get(key))]
    return [mask]


def assert_allowed(space: spaces.Space[Any], task_action: Any, mask: Any) -> None:
    for (leaf, value), leaf_mask in zip(
        leaf_values(space, task_action), leaf_masks(space, mask), strict=True
    ):
        if leaf_mask is None:
            continue
        if isinstance(leaf, spaces.MultiBinary):
            forced = leaf_mask != 2
            np.testing.assert_array_equal(value[forced], leaf_mask[forced])
        elif isinstance(leaf, spaces.Discrete):
            assert leaf_mask[value - leaf.start] == 1
        else:
            flat_mask = np.concatenate([np.ravel(m) for m in leaf_mask])
            offsets = np.r_[0, np.cumsum(leaf.nvec.ravel())[:-1]]
            index = offsets + (np.ravel(value) - np.ravel(leaf.start))
            assert np.all(flat_mask[index] == 1)


@given(composite_spaces(max_leaves=4), st.data())
def test_masks_are_never_violated(space, data):
    masks = [data.draw(masks_for(space)) for _ in range(3)]
    sampling = data.draw(st.sampled_from(["sample", "greedy"]))
    env = SurrogateProbabilityEnv(SpaceEnv(space, masks), sampling=sampling)
    env.reset(seed=data.draw(st.integers(0, 2**16)))
    for t in range(6):
        info = env.step(data.draw(finite_actions(env.layout.size)))[-1]
        assert_allowed(space, info["task_action"], masks[t % 3])


def test_a_masked_leaf_falls_back_to_its_allowed_actions():
    mask = (np.array([0, 0, 1], np.int8), {"bits": np.array([0, 2], np.int8)}, None)
    env = SurrogateProbabilityEnv(SpaceEnv(NESTED, [mask]))
    env.reset(seed=0)
    info = env.step(NESTED_ACTION)[-1]
    np.testing.assert_array_equal(info["action_probs"][0], [0.0, 0.0, 1.0])
    np.testing.assert_allclose(info["action_probs"][1]["bits"], [0.0, 0.1])
    assert info["task_action"][0] == 1 and info["task_action"][1]["bits"][0] == 0
    ignoring = SurrogateProbabilityEnv(SpaceEnv(NESTED, [mask]), respect_action_mask=False)
    ignoring.reset(seed=0)
    np.testing.assert_allclose(ignoring.step(NESTED_ACTION)[-1]["action_probs"][0], [0.2, 0.5, 0.3])


@pytest.mark.parametrize(
    ("mask", "match"),
    [
        ([np.ones(3)], r"mask at path \(\) must be a tuple of 3 masks .*received \[array"),
        ((None, {"speed": 1}, None), r"keys among \['bits', 'grid'\].*received \{'speed': 1\}"),
        ((None, [1, 1], None), r"path \(1,\) must be a dict with keys"),
        ((None, None, np.ones(1)), r"Box leaf at path \(2,\) takes no action mask"),
        ((np.ones(2), None, None), r"Discrete\(3, start=-1\) leaf at path \(0,\) must have 3"),
        ((None, {"bits": np.array([0, 3])}, None), r"hold 0 \(bit is 0\), 1 .*received"),
        ((None, {"grid": (np.ones(2), np.ones(2))}, None), r"must have 5 entries"),
    ],
)
def test_misfit_masks_raise_value_errors_naming_them(mask, match):
    env = SurrogateProbabilityEnv(SpaceEnv(NESTED, [mask]))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(NESTED_ACTION)


# --- seeding, checkers, vector envs, deployment ---


def trajectory(env: gym.Env, seed: int | None, steps: int = 15) -> list[tuple[Any, Any]]:
    obs, _ = env.reset(seed=seed)
    out = []
    for _ in range(steps):
        obs, _, _, _, info = env.step(NESTED_ACTION)
        out.append((obs.copy(), spaces.flatten(NESTED, info["task_action"]).tolist()))
    return out


def test_reset_with_a_seed_reproduces_the_trajectory_and_leaves_the_envs_stream_alone():
    env = SurrogateProbabilityEnv(SpaceEnv(NESTED))
    first = trajectory(env, 4)
    assert trajectory(env, 4) == first
    assert trajectory(env, None) != trajectory(env, None)
    raw = SpaceEnv(NESTED)
    raw.reset(seed=4)
    observations = [raw.step(NESTED.sample())[0] for _ in range(15)]
    assert [obs.tolist() for obs, _ in first] == [obs.tolist() for obs in observations]


@pytest.mark.parametrize("name", SPACES)
@pytest.mark.parametrize("wrapper", [SurrogateProbabilityEnv, SurrogateLogitEnv])
def test_gymnasium_and_sb3_check_env_pass(name, wrapper):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the advice of a [-1, 1] box; the wrapper note
        check_env(wrapper(SpaceEnv(SPACES[name])), skip_render_check=True)
        sb3_check_env(wrapper(SpaceEnv(SPACES[name])))


@pytest.mark.parametrize("name", SPACES)
def test_single_and_vector_wrappers_agree(name):
    space = SPACES[name]
    single = SurrogateProbabilityEnv(SpaceEnv(space), sampling="greedy")
    envs = gym.vector.SyncVectorEnv([lambda: SpaceEnv(space)] * 3)
    vector = SurrogateProbabilityVectorEnv(envs, sampling="greedy")
    assert vector.single_action_space == single.action_space
    assert vector.layout == single.layout
    single.reset(seed=0)
    vector.reset(seed=0)
    actions = vector.action_space.sample()
    infos = vector.step(actions)[-1]
    per_env = list(gym.vector.utils.iterate(envs.action_space, infos["task_action"]))
    for i in range(3):
        info = single.step(actions[i])[-1]
        assert space.contains(per_env[i])
        np.testing.assert_array_equal(
            spaces.flatten(space, info["task_action"]), spaces.flatten(space, per_env[i])
        )
        for (_, p_single), (_, p_vector) in zip(
            leaf_values(space, info["action_probs"]),
            leaf_values(space, sub_env(infos["action_probs"], i)),
            strict=True,
        ):
            np.testing.assert_array_equal(p_single, p_vector)
    np.testing.assert_array_equal(infos["_task_action"], [True] * 3)
    vector.close()


def test_vector_sampling_matches_the_probabilities_in_every_sub_env():
    envs = SurrogateProbabilityVectorEnv(gym.vector.SyncVectorEnv([lambda: SpaceEnv(HYBRID)] * 2))
    envs.reset(seed=1)
    actions = np.array([[0.2, 0.3, 0.5, 0.0, 0.0, 0.0], [1.0, 0.0, 3.0, 9.0, -9.0, 0.5]])
    counts = np.zeros((2, 3), np.int64)
    for _ in range(3000):
        infos = envs.step(actions)[-1]
        counts[np.arange(2), infos["task_action"][0]] += 1
    np.testing.assert_array_equal(
        infos["task_action"][1][1], np.array([1.0, -1.0, 0.5], np.float32)
    )
    assert chi_square_pvalue(counts[0], actions[0, :3]) > ALPHA
    assert chi_square_pvalue(counts[1], np.array([0.25, 0.0, 0.75])) > ALPHA and counts[1, 1] == 0


def test_vector_masks_are_read_per_sub_env_from_gymnasiums_vector_infos():
    mask = (np.array([0, 0, 1], np.int8), {"bits": np.array([1, 1], np.int8)}, None)
    envs = gym.vector.SyncVectorEnv([lambda: SpaceEnv(NESTED, [mask]), lambda: SpaceEnv(NESTED)])
    vector = SurrogateProbabilityVectorEnv(envs)
    vector.reset(seed=0)
    for _ in range(20):  # through an autoreset, where the action is ignored
        infos = vector.step(np.stack([NESTED_ACTION] * 2))[-1]
        choice, parts, _ = infos["task_action"]
        if infos["_task_action"][0]:
            assert choice[0] == 1 and np.all(parts["bits"][0] == 1)
    assert set(choice[1:].tolist()) <= {-1, 0, 1}
    dicts = gym.vector.SyncVectorEnv(
        [lambda: SpaceEnv(SPACES["dict"], [{"press": np.zeros((2, 2), np.int8)}])] * 2
    )
    vector = SurrogateProbabilityVectorEnv(dicts)
    vector.reset(seed=0)
    infos = vector.step(np.ones((2, 6)))[-1]
    np.testing.assert_array_equal(infos["task_action"]["press"], np.zeros((2, 2, 2)))


def test_logit_vector_env_and_bad_batches():
    envs = gym.vector.SyncVectorEnv([lambda: SpaceEnv(NESTED)] * 2)
    vector = SurrogateLogitVectorEnv(envs, bound=3.0)
    assert vector.single_action_space.shape == (11,)
    vector.reset(seed=0)
    batch = np.stack([NESTED_ACTION] * 2)
    batch[1, 10] = np.nan
    with pytest.raises(ValueError, match="surrogate action must be finite"):
        vector.step(batch)
    assert all(env.actions == [] for env in envs.envs)


def test_task_policy_deploys_on_a_composite_task():
    surrogate = SurrogateProbabilityEnv(SpaceEnv(NESTED))
    policy = TaskPolicy(lambda obs: NESTED_ACTION, sampling="greedy", env=surrogate)
    action = policy(np.zeros(1))
    assert NESTED.contains(action) and action[0] == 0
    assert policy(np.zeros(1), (np.array([1, 0, 0]), None, None))[0] == -1
    np.testing.assert_allclose(policy.probabilities(np.zeros(1))[1]["bits"], [0.8, 0.1])
    on_task, again = (
        TaskPolicy(lambda obs: NESTED_ACTION, seed=0, env=SpaceEnv(NESTED)) for _ in range(2)
    )
    first = [on_task(None) for _ in range(5)]
    assert all(NESTED.contains(action) for action in first)
    flat = [spaces.flatten(NESTED, action).tolist() for action in first]
    assert flat == [spaces.flatten(NESTED, again(None)).tolist() for _ in range(5)]


def test_the_sampler_can_be_used_directly_and_validates_its_options():
    layout = CompositeLayout.from_space(HYBRID)
    sampler = CompositeSampler(layout, SimplexNormalization(), "greedy", seed=0)
    actions, probs = sampler.draw_batch(np.array([[0, 1, 0, 0.5, 2, -2], [3, 0, 0, 0, 0, 0]]))
    np.testing.assert_array_equal(actions[0], [1, 0])
    np.testing.assert_array_equal(actions[1], np.array([[0.5, 1, -1], [0, 0, 0]], np.float32))
    assert probs[1] is None and probs[0].shape == (2, 3)
    with pytest.raises(ValueError, match="sampling must be one of"):
        CompositeSampler(layout, SimplexNormalization(), "argmax")
    with pytest.raises(TypeError, match="respect_action_mask must be a bool"):
        SurrogateProbabilityEnv(SpaceEnv(HYBRID), respect_action_mask=1)


def test_make_wraps_composite_envs():
    gym.register("saei-test/Nested-v0", entry_point=lambda: SpaceEnv(NESTED))
    env = saei.make("saei-test/Nested-v0", sampling="greedy")
    assert env.action_space.shape == (11,)
    envs = saei.make_vec("saei-test/Nested-v0", num_envs=2)
    envs.reset(seed=0)
    assert envs.step(np.stack([NESTED_ACTION] * 2))[-1]["task_action"][0].shape == (2,)
    envs.close()


def test_a_one_component_multidiscrete_task_gets_an_array_of_its_space():
    env = SurrogateProbabilityEnv(SpaceEnv(spaces.MultiDiscrete([3])))
    env.reset(seed=0)
    task_action = env.step(np.array([0.0, 1.0, 0.0]))[-1]["task_action"]
    np.testing.assert_array_equal(task_action, [1])
    assert env.env.action_space.contains(task_action)


def test_the_docs_worked_example_runs_and_prints_what_it_says(capsys):
    from pathlib import Path

    page = (Path(__file__).resolve().parents[1] / "docs" / "composite_actions.md").read_text()
    snippet = page.split("```python\n")[1].split("```")[0]
    exec(compile(snippet, "composite_actions.md", "exec"), {})
    printed = capsys.readouterr().out
    for line in snippet.splitlines():
        if line.startswith("# ") and "(" in line:  # the expected output of the print above it
            assert line[2:] in printed


def test_registered_composite_ids_round_trip_their_spec():
    gym.register("saei-test/Hybrid-v0", entry_point=lambda: SpaceEnv(HYBRID))
    assert saei.register_surrogate("saei-test/Hybrid-v0", surrogate="logit", bound=2.0) == (
        "saei/SurrogateHybrid-v0"
    )
    env = gym.make("saei/SurrogateHybrid-v0")
    assert env.action_space == gym.spaces.Box(
        np.array([-2, -2, -2, -1, -1, -1], np.float32), np.array([2, 2, 2, 1, 1, 1], np.float32)
    )
    spec = gym.envs.registration.EnvSpec.from_json(
        gym.make("saei/SurrogateParameterisedTarget-v0").spec.to_json()
    )
    assert spec.additional_wrappers[-1].name == "SurrogateProbabilityEnv"


def test_the_space_strategy_refuses_bad_sizes():
    with pytest.raises(ValueError, match="max_leaves must be >= 1, received 0"):
        composite_spaces(max_leaves=0)
    with pytest.raises(TypeError, match="max_leaves must be an int, received 2.0"):
        composite_spaces(max_leaves=2.0)
