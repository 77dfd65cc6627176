"""benchmarks/critic_diagnosis.py: the critic against Monte-Carlo returns (issue 24's diagnosis)."""

import numpy as np
import pytest

from agents import train as train_cli
from tests.helpers import load_benchmark

diagnosis = load_benchmark("critic_diagnosis")

QUICK = ["--env", "CartPole-v1", "--total-steps", "300", "--learning-starts", "100"]
QUICK += ["--checkpoint-every", "300", "--no-progress"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    parent = tmp_path_factory.mktemp("diagnosis")
    made = {}
    for algo, flags in [("psadpg", ["--ent-coef", "0.5"]), ("dqn", [])]:
        made[algo] = parent / f"{algo}-CartPole-v1-seed0"
        assert train_cli.main([algo, *QUICK, *flags, "--out", str(made[algo])]) == 0
    return made


def test_psadpg_gets_the_critic_error_and_the_actor_gradients(runs):
    result = diagnosis.diagnose(runs["psadpg"], episodes=3, max_steps=500)
    # CartPole's episodes end well before 500 steps here, so every state counts
    assert result["states"] == sum(result["episode_lengths"])
    assert result["bias"] == pytest.approx(result["mean_q"] - result["mean_mc_return"])
    assert result["rmse"] >= abs(result["bias"])
    assert result["actor_grad_norm"] > 0 and result["dq_dp_tangent_norm"] > 0
    assert 0 < result["policy_entropy"] <= np.log(2) + 1e-6


def test_the_soft_value_adds_the_discounted_entropy_of_the_states_after_t():
    rewards, bonus = np.array([1.0, 1.0, 1.0]), np.array([0.1, 0.2, 0.3])
    # G_0 = 1 + g (0.2 + 1) + g^2 (0.3 + 1), as the soft target r + g (Q' + alpha H') unrolls
    g = 0.5
    shaped = rewards + g * np.append(bonus[1:], 0.0)
    assert diagnosis.discounted_returns(shaped, g)[0] == pytest.approx(1 + g * 1.2 + g**2 * 1.3)


def test_dqn_is_diagnosed_on_its_greedy_values(runs):
    result = diagnosis.diagnose(runs["dqn"], episodes=2, max_steps=500)
    assert result["states"] == sum(result["episode_lengths"])
    assert "actor_grad_norm" not in result


def test_too_few_finished_states_is_one_line(runs, capsys):
    with pytest.raises(SystemExit) as stop:
        diagnosis.main([str(runs["dqn"]), "--episodes", "1", "--max-steps", "5"])
    message = str(stop.value)
    assert "0 states with a finished return (episodes cut at 5 steps lose their last 5)" in message
    assert len(message.splitlines()) == 1
