"""benchmarks/critic_diagnosis.py: the critic against Monte-Carlo returns (issue 24's diagnosis)."""

import doctest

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


def test_the_returns_follow_the_k_step_soft_target_and_drop_unfinished_tails():
    rewards, bonus = np.ones(6), np.full(6, 0.5)
    g, done = diagnosis.soft_returns(rewards, bonus, True, 0.9, 3)
    # G_0 = sum_i 0.9^i + 0.9^3 * 0.5 (the bootstrap at t + 3 only; t + 6 is past the end)
    assert g[0] == pytest.approx(sum(0.9**i for i in range(6)) + 0.9**3 * 0.5)
    assert g[3] == pytest.approx(1 + 0.9 + 0.81) and done.all()
    # a time limit: the last 3 / (1 - 0.9) = 30 states of a 40-step episode are unfinished
    _, done = diagnosis.soft_returns(np.ones(40), np.zeros(40), False, 0.9, 1)
    assert done.tolist() == [True] * 10 + [False] * 30


def test_a_time_limited_episode_is_not_taken_for_a_finished_one(tmp_path):
    out = tmp_path / "psadpg-MountainCar-v0-seed0"
    argv = ["psadpg", *QUICK[2:], "--env", "MountainCar-v0", "--gamma", "0.99", "--out", str(out)]
    assert train_cli.main(argv) == 0
    # every episode ends at MountainCar's 200-step limit, within 300 steps (3 / (1 - 0.99)) of
    # its start: no state has a finished return
    with pytest.raises(ValueError, match="0 states with a finished return"):
        diagnosis.diagnose(out, episodes=2, max_steps=5000)


def test_dqn_is_diagnosed_on_its_greedy_values(runs):
    result = diagnosis.diagnose(runs["dqn"], episodes=2, max_steps=500)
    assert result["states"] == sum(result["episode_lengths"])
    assert "actor_grad_norm" not in result


def _refused(capsys, argv):
    with pytest.raises(SystemExit) as stop:
        diagnosis.main(argv)
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    return err[-1]


def test_too_few_finished_states_is_one_line(runs, capsys):
    message = _refused(capsys, [str(runs["dqn"]), "--episodes", "1", "--max-steps", "5"])
    assert "0 states with a finished return (episodes that do not terminate" in message


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--episodes", "0"], "argument --episodes: must be at least 1, got 0"),
        (["--max-steps", "-1"], "argument --max-steps: must be at least 1, got -1"),
        (["--json", "/no/such/dir/x.json"], "--json /no/such/dir/x.json: /no/such/dir is not a"),
    ],
)
def test_bad_flags_are_refused_before_any_episode(runs, capsys, flags, message):
    assert message in _refused(capsys, [str(runs["dqn"]), *flags])


def test_a_missing_run_is_one_line(tmp_path, capsys):
    assert "no checkpoint at" in _refused(capsys, [str(tmp_path / "nothing")])


def test_the_docstring_example_runs():
    assert doctest.testmod(diagnosis).failed == 0
