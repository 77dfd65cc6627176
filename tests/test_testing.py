"""saei.testing: the hypothesis strategies users build their own property tests on."""

from __future__ import annotations

import subprocess
import sys
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from saei.mdp import TabularMDP
from saei.testing import MIN_TERMINATION, mdps, stochastic_policies


@given(mdps(min_states=2, max_states=4, min_actions=2, max_actions=3))
def test_sizes_and_discount_are_within_bounds(mdp: TabularMDP) -> None:
    assert 2 <= mdp.n_states <= 4 and 2 <= mdp.n_actions <= 3
    assert 0.0 <= mdp.gamma <= 0.95
    assert np.all(np.abs(mdp.R) <= 1.0)


@given(st.data())
def test_terminating_mdps_terminate_under_every_policy(data: st.DataObject) -> None:
    mdp = data.draw(mdps(max_states=4, terminating=True))
    goal = mdp.n_states - 1
    assert mdp.terminal[goal]
    live = ~mdp.terminal
    assert np.all(mdp.P[live][..., goal] >= MIN_TERMINATION - 1e-12)
    # so any policy, deterministic rows included, has a finite value even with gamma = 1
    undiscounted = TabularMDP(mdp.P, mdp.R, 1.0, mdp.initial)
    assert np.isfinite(undiscounted.evaluate(data.draw(stochastic_policies(mdp)))).all()


@given(mdps(min_states=3, max_states=3, sparse=False))
def test_dense_rows_reach_every_state(mdp: TabularMDP) -> None:
    assert np.all(mdp.P > 0)


@given(mdps(min_states=5, max_states=5, sparse=True, reward_bound=10.0))
def test_sparse_rows_draw_zeros_and_rewards_respect_the_bound(mdp: TabularMDP) -> None:
    assert np.all(np.abs(mdp.R) <= 10.0)
    assert np.all((mdp.P > 0).sum(axis=-1) >= 1)


def test_sparse_rows_are_mostly_zero() -> None:
    zero_fractions: list[float] = []

    @given(mdps(min_states=5, max_states=5, sparse=True))
    def collect(mdp: TabularMDP) -> None:
        zero_fractions.append(float(np.mean(mdp.P == 0)))

    collect()
    # measured: the mean is about 0.7 with a per-MDP spread of about 0.1, so over 60 MDPs
    # 0.5 is more than ten standard errors below it
    assert np.mean(zero_fractions) > 0.5


@given(mdps(gamma=0.3))
def test_a_fixed_gamma_is_used(mdp: TabularMDP) -> None:
    assert mdp.gamma == 0.3


@given(st.data())
def test_stochastic_policies_are_valid_policy_matrices(data: st.DataObject) -> None:
    mdp = data.draw(mdps())
    pi = data.draw(stochastic_policies(mdp))
    assert pi.shape == (mdp.n_states, mdp.n_actions)
    assert np.all(pi >= 0)
    np.testing.assert_allclose(pi.sum(axis=1), 1.0, atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"min_states": 0}, ValueError, "min_states must be >= 1, received 0"),
        ({"max_actions": 1.5}, TypeError, "max_actions must be an int, received 1.5"),
        ({"min_states": 4, "max_states": 2}, ValueError, "min_states must be <= max_states"),
        ({"gamma": 1.0}, ValueError, "gamma=1 needs terminating=True"),
        ({"gamma": 2.0}, ValueError, r"gamma must be in \[0, 1\], received 2.0"),
        ({"gamma": "0.5"}, TypeError, "gamma must be a real number or None, received '0.5'"),
        ({"reward_bound": 0.0}, ValueError, "reward_bound must be finite and > 0, received 0.0"),
    ],
)
def test_mdps_rejects_bad_arguments(
    kwargs: dict[str, Any], error: type[Exception], match: str
) -> None:
    with pytest.raises(error, match=match):
        mdps(**kwargs)


def test_stochastic_policies_needs_an_mdp() -> None:
    with pytest.raises(TypeError, match="mdp must be a TabularMDP, received int"):
        stochastic_policies(3)  # type: ignore[arg-type]


def test_importing_saei_does_not_import_hypothesis() -> None:
    code = "import sys, saei, saei.mdp, saei.envs; print('hypothesis' in sys.modules)"
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    assert result.stdout.strip() == "False"
