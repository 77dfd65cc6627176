"""Validation and simplex maps: every mode, every bad input, any finite input."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from saei.simplex import (
    SimplexNormalization,
    TemperedSoftmax,
    as_finite_array,
    mask_columns,
    mask_probabilities,
    normalize,
    project_onto_simplex,
    softmax,
    strict_tolerance,
    validated,
)

finite = st.floats(-1e308, 1e308, allow_nan=False, allow_infinity=False)
vectors = hnp.arrays(np.float64, st.integers(1, 12), elements=finite)
batches = hnp.arrays(
    np.float64, hnp.array_shapes(min_dims=2, max_dims=3, max_side=6), elements=finite
)


def assert_on_simplex(p: np.ndarray) -> None:
    assert np.all(p >= 0.0) and np.all(np.isfinite(p))
    np.testing.assert_allclose(p.sum(axis=-1), 1.0, atol=1e-9)


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        ([0.5, float("nan")], "must be finite, received \\[0.5, nan\\]"),
        ([float("inf"), 0.0], "must be finite, received \\[inf, 0.0\\]"),
        ([-float("inf"), 0.0], "must be finite"),
        (
            [0.5, 0.2, 0.3],
            "must have shape \\(2,\\), received \\[0.5, 0.2, 0.3\\] of shape \\(3,\\)",
        ),
        (
            [[0.5, 0.5]],
            "must have shape \\(2,\\), received \\[\\[0.5, 0.5\\]\\] of shape \\(1, 2\\)",
        ),
        (0.5, "must have shape \\(2,\\), received 0.5 of shape \\(\\)"),
        (["a", "b"], "real numeric array of shape \\(2,\\), received \\['a', 'b'\\]"),
        (
            [[0.5], [0.2, 0.3]],
            "numeric array of shape \\(2,\\), received \\[\\[0.5\\], \\[0.2, 0.3\\]\\]",
        ),
        (None, "received None"),
        ({"p": 1}, "received \\{'p': 1\\}"),
        (np.array([1 + 2j, 0]), "real numeric array"),
    ],
)
def test_as_finite_array_rejects_bad_input_with_the_value(bad, match):
    with pytest.raises(ValueError, match=match):
        as_finite_array(bad, (2,))


def test_as_finite_array_accepts_ints_bools_and_lists():
    np.testing.assert_array_equal(as_finite_array([1, 0], (2,)), [1.0, 0.0])
    np.testing.assert_array_equal(as_finite_array(np.array([True, False]), (2,)), [1.0, 0.0])
    assert as_finite_array((0.25, 0.75), (2,)).dtype == np.float64
    assert validated(np.float32([0.5, 0.5]), (2,)).dtype == np.float32


@given(vectors)
def test_sum_normalization_is_clipped_and_rescaled(x):
    p = normalize(x, "sum")
    assert_on_simplex(p)
    positive = np.maximum(x, 0.0)
    if positive.max() == 0.0:
        np.testing.assert_allclose(p, 1.0 / x.size)
    else:
        # Proportional to the clipped input (compare after scaling by the max: no overflow).
        expected = positive / positive.max()
        np.testing.assert_allclose(p, expected / expected.sum(), rtol=1e-12, atol=1e-300)


@given(vectors)
def test_projection_is_the_closest_simplex_point(x):
    p = project_onto_simplex(x)
    assert_on_simplex(p)
    # KKT: p_i = max(z_i - tau, 0) for one threshold tau, with z = x - max(x).
    with np.errstate(over="ignore"):
        z = np.maximum(x - x.max(), -1.0)
    support = p > 0
    tau = (z[support] - p[support]).mean()
    np.testing.assert_allclose(p, np.maximum(z - tau, 0.0), atol=1e-9)


def test_projection_known_values_and_identity_on_the_simplex():
    np.testing.assert_allclose(project_onto_simplex(np.array([0.5, 0.9, -2.0])), [0.3, 0.7, 0.0])
    point = np.array([0.2, 0.3, 0.5])
    np.testing.assert_allclose(project_onto_simplex(point), point)
    np.testing.assert_allclose(project_onto_simplex(np.array([1e308, -1e308])), [1.0, 0.0])


def test_sum_normalization_survives_overflowing_sums():
    np.testing.assert_allclose(normalize(np.array([1e308, 1e308, 0.0])), [0.5, 0.5, 0.0])
    np.testing.assert_allclose(normalize(np.array([1.7e308, 1e308])), [1.7 / 2.7, 1 / 2.7])


@given(batches)
def test_batched_maps_equal_row_by_row_maps(x):
    for mode in ("sum", "project"):
        rows = np.array([normalize(row, mode) for row in x.reshape(-1, x.shape[-1])])
        np.testing.assert_allclose(normalize(x, mode).reshape(rows.shape), rows, atol=1e-12)
    rows = np.array([softmax(row) for row in x.reshape(-1, x.shape[-1])])
    np.testing.assert_allclose(softmax(x).reshape(rows.shape), rows, atol=1e-12)


def test_strict_accepts_probability_vectors_and_rejects_the_rest():
    np.testing.assert_allclose(normalize(np.array([0.25, 0.75]), "strict"), [0.25, 0.75])
    nearly = np.array([0.5, 0.5 + np.finfo(float).eps])
    assert normalize(nearly, "strict").sum() == pytest.approx(1.0)
    with pytest.raises(ValueError, match="normalization='strict' expects a probability vector"):
        normalize(np.array([0.5, 0.6]), "strict")
    with pytest.raises(ValueError, match="received \\[-0.5  1.5\\]"):
        normalize(np.array([-0.5, 1.5]), "strict")
    with pytest.raises(ValueError, match="strict"):
        normalize(np.array([1e308, 1e308]), "strict")


def test_unknown_normalization_is_refused():
    with pytest.raises(ValueError, match="normalization must be one of .*received 'l2'"):
        normalize(np.array([1.0]), "l2")
    with pytest.raises(ValueError, match="received 'l2'"):
        SimplexNormalization("l2")


@given(vectors, st.floats(0.01, 100.0))
def test_softmax_is_on_the_simplex_and_shift_invariant(x, temperature):
    p = softmax(x, temperature)
    assert_on_simplex(p)
    shifted = softmax(np.clip(x, -1e6, 1e6) + 3.0, temperature)
    np.testing.assert_allclose(softmax(np.clip(x, -1e6, 1e6), temperature), shifted, atol=1e-9)


@pytest.mark.parametrize("temperature", [0.0, -1.0, float("inf"), float("nan"), "1"])
def test_tempered_softmax_rejects_bad_temperatures(temperature):
    with pytest.raises(ValueError, match="temperature must be a positive finite float"):
        TemperedSoftmax(temperature)


def test_masking_removes_masked_mass_and_falls_back_to_uniform():
    np.testing.assert_allclose(
        mask_probabilities(np.array([0.5, 0.25, 0.25]), [0, 1, 1]), [0, 0.5, 0.5]
    )
    np.testing.assert_allclose(
        mask_probabilities(np.array([1.0, 0.0, 0.0]), [0, 1, 1]), [0, 0.5, 0.5]
    )
    # Nothing allowed: the vector is left as it is.
    np.testing.assert_allclose(mask_probabilities(np.array([0.2, 0.8]), [0, 0]), [0.2, 0.8])
    probs = np.array([[0.5, 0.5], [1.0, 0.0]])
    allowed = np.array([[True, False], [False, True]])
    np.testing.assert_allclose(mask_columns(probs.T, allowed.T).T, [[1.0, 0.0], [0.0, 1.0]])


@given(vectors)
def test_fast_paths_agree_with_the_full_maps(x):
    action = np.abs(x).astype(np.float64)
    fast = SimplexNormalization("sum").fast(action, action.size)
    if fast is not None:
        np.testing.assert_allclose(fast, normalize(action), rtol=1e-12, atol=1e-300)
    logits = np.clip(x, -1e3, 1e3)
    fast_softmax = TemperedSoftmax(2.0).fast(logits, logits.size)
    assert fast_softmax is not None
    np.testing.assert_allclose(fast_softmax, softmax(logits, 2.0), atol=1e-12)


def probability_vectors(dtype, n: int, count: int = 500) -> np.ndarray:
    """Probability vectors computed in ``dtype`` (``w / w.sum()``), as an agent would."""
    w = np.random.default_rng(n).random((count, n)).astype(dtype)
    return (w / w.sum(axis=1, keepdims=True)).astype(dtype)


@pytest.mark.parametrize("dtype", [np.float16, np.float32, np.float64])
@pytest.mark.parametrize("n", [2, 3, 18])
def test_strict_accepts_probability_vectors_computed_in_any_float_format(dtype, n):
    p = probability_vectors(dtype, n)
    for x in (p, p.astype(np.float64)):  # the container does not matter, the values do
        assert_on_simplex(normalize(x.astype(np.float64), "strict"))
    env_probs = SimplexNormalization("strict").columns(p.astype(np.float64).T)
    assert_on_simplex(env_probs.T)


def test_strict_tolerance_is_n_eps_of_the_narrowest_format_holding_the_values():
    eps16, eps32, eps64 = (float(np.finfo(t).eps) for t in (np.float16, np.float32, np.float64))
    columns = np.array(
        [
            [0.5, 0.1, np.float32(0.1), 1e10],
            [0.5, 0.9, np.float32(0.9), 0.0],
            [0.0, 0.0, 0.0, 0.0],
        ]
    )
    np.testing.assert_array_equal(
        strict_tolerance(columns), 3 * np.array([eps16, eps64, eps32, eps32])
    )
    # The float16 vector of the issue: sum off by 1.2e-4, within 2 * eps16.
    p16 = np.array([0.1, 0.9], dtype=np.float16)
    assert abs(float(p16.astype(float).sum()) - 1.0) > 1e-5
    np.testing.assert_allclose(normalize(p16.astype(float), "strict").sum(), 1.0)
    # Beyond the tolerance of its format: refused, with the tolerance named.
    off16 = np.array([0.5, 0.5 + 4 * eps16]).astype(np.float16).astype(float)
    with pytest.raises(ValueError, match=r"within n \* eps .*tolerance \[?0.0019"):
        normalize(off16, "strict")
    with pytest.raises(ValueError, match="expects a probability vector"):
        normalize(np.array([0.5, 0.5 + 1e-6]), "strict")  # float64 values, off by 1e-6
