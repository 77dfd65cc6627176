"""The sampling step phi: inversion sampling, generators, the ActionSampler."""

import numpy as np
import pytest
from gymnasium import spaces
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from saei.sampling import (
    ActionSampler,
    UniformStream,
    index_columns,
    index_from_uniform,
    indices_from_uniform,
    sampling_generator,
)
from saei.simplex import SimplexNormalization, TemperedSoftmax, normalize
from saei.spaces import ActionLayout
from tests.helpers import ALPHA, chi_square_pvalue

weights = hnp.arrays(
    np.float64,
    st.integers(1, 10),
    elements=st.one_of(st.just(0.0), st.floats(0.0, 1e6), st.floats(0.0, 1e-300)),
)
uniforms = st.floats(0.0, 1.0, exclude_max=True)


def sampler(space, sampling="sample", seed=0, probability_map=None):
    return ActionSampler(
        ActionLayout.from_space(space), probability_map or SimplexNormalization(), sampling, seed
    )


@given(weights, uniforms)
def test_inversion_never_picks_zero_probability_and_both_kernels_agree(w, u):
    probs = normalize(w)
    index = index_from_uniform(probs.tolist(), u)
    assert probs[index] > 0.0
    assert index == int(indices_from_uniform(probs[None], np.array([u]))[0])
    assert index == int(index_columns(probs[:, None], np.array([u]))[0])


def test_inversion_picks_the_last_action_with_mass_when_rounding_leaves_u_above_the_total():
    assert index_from_uniform([0.3, 0.3, 0.0], 0.9999) == 1
    np.testing.assert_array_equal(
        indices_from_uniform(np.array([[0.3, 0.3, 0.0]]), np.array([0.9999])), [1]
    )


def test_generators_are_seeded_and_salted():
    a = sampling_generator(7).random(5)
    np.testing.assert_array_equal(a, sampling_generator(7).random(5))
    # The salt keeps the stream apart from an env's generator seeded with the same int.
    assert not np.allclose(a, np.random.default_rng(7).random(5))
    np.testing.assert_array_equal(
        sampling_generator([1, 2]).random(3), sampling_generator([1, 2]).random(3)
    )


def test_uniform_stream_reseeds_and_takes():
    stream = UniformStream(seed=1, block=4)
    first = stream.take(10)
    stream.reseed(1)
    assert stream.take(10) == first
    assert all(0.0 <= u < 1.0 for u in first)


def test_single_draws_match_their_probabilities():
    s = sampler(spaces.Discrete(4, start=10), seed=123)
    action = np.array([0.1, 0.0, 0.6, 0.3], dtype=np.float32)
    draws = np.array([s.draw(action)[0] for _ in range(20_000)]) - 10
    counts = np.bincount(draws, minlength=4)
    assert counts[1] == 0
    assert chi_square_pvalue(counts, normalize(action.astype(np.float64))) > ALPHA


def test_batch_draws_match_their_probabilities():
    s = sampler(spaces.Discrete(3), seed=5)
    probs = np.array([[0.2, 0.3, 0.5], [0.0, 1.0, 0.0], [0.5, 0.0, 0.5]])
    actions = np.repeat(probs, 5000, axis=0)
    task_actions, returned = s.draw_batch(actions)
    np.testing.assert_allclose(returned, actions)
    for row, p in enumerate(probs):
        counts = np.bincount(task_actions[row * 5000 : (row + 1) * 5000], minlength=3)
        assert np.all(counts[p == 0] == 0)
        assert chi_square_pvalue(counts, p) > ALPHA


def test_greedy_takes_the_first_most_likely_action():
    s = sampler(spaces.Discrete(3), sampling="greedy")
    assert s.draw(np.array([0.4, 0.4, 0.2]))[0] == 0
    assert s.draw([0.1, 0.2, 0.7])[0] == 2
    np.testing.assert_array_equal(
        s.draw_batch(np.array([[0.1, 0.9, 0.0], [1.0, 0.0, 0.0]]))[0], [1, 0]
    )


def test_multidiscrete_blocks_are_normalised_and_sampled_separately():
    s = sampler(spaces.MultiDiscrete([2, 3], start=[5, -1]), seed=0)
    action, probs = s.draw(np.array([2.0, 2.0, 0.0, 0.0, 3.0]))
    np.testing.assert_allclose(probs, [0.5, 0.5, 0.0, 0.0, 1.0])
    assert action.dtype == np.int64 and action[1] == 1 and action[0] in (5, 6)
    actions, probs = s.draw_batch(np.array([[1.0, 0.0, 0.0, 1.0, 0.0]] * 3))
    np.testing.assert_array_equal(actions, [[5, 0]] * 3)


def test_masks_are_applied_in_every_form():
    s = sampler(spaces.Discrete(3), seed=0)
    assert all(s.draw(np.array([0.9, 0.1, 0.0]), np.array([0, 1, 1]))[0] == 1 for _ in range(50))
    multi = sampler(spaces.MultiDiscrete([2, 2]), seed=0)
    action, probs = multi.draw(np.ones(4), (np.array([1, 0]), np.array([0, 1])))
    np.testing.assert_array_equal(action, [0, 1])
    with pytest.raises(
        ValueError, match="action mask must have shape \\(3,\\).*received shape \\(2,\\)"
    ):
        s.draw(np.ones(3), np.array([1, 0]))


def test_logit_sampler_uses_the_softmax():
    s = sampler(spaces.Discrete(2), probability_map=TemperedSoftmax(1.0))
    np.testing.assert_allclose(s.draw(np.array([0.0, np.log(3.0)]))[1], [0.25, 0.75])


def test_bad_sampling_mode_and_bad_batches_are_refused():
    with pytest.raises(
        ValueError, match="sampling must be one of \\('sample', 'greedy'\\), received 'max'"
    ):
        sampler(spaces.Discrete(2), sampling="max")
    s = sampler(spaces.Discrete(2))
    with pytest.raises(ValueError, match="must have shape \\(3, 2\\)"):
        s.draw_batch(np.ones((3, 3)))
    with pytest.raises(ValueError, match="must have shape"):
        s.draw_batch(0.5)
    with pytest.raises(ValueError, match="must be finite"):
        s.draw_batch(np.array([[0.5, np.nan]]))


def test_layout_rejects_other_spaces_by_name():
    with pytest.raises(TypeError, match="Discrete or MultiDiscrete action space, received Box"):
        ActionLayout.from_space(spaces.Box(0, 1, (2,)))
    with pytest.raises(TypeError, match="received MultiBinary"):
        ActionLayout.from_space(spaces.MultiBinary(3))
