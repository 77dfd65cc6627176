"""benchmarks/critic_diagnosis.py: the critic against Monte-Carlo returns (issue 24's diagnosis)."""

import doctest
import json
import shutil

import numpy as np
import pytest
import torch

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


def _sb3_run(parent, algo, policy, *flags, kwargs='{"learning_starts": 100}'):
    """An SB3 run through the wrapper, as benchmarks/minatar_sb3.py trains it (200 steps)."""
    pytest.importorskip("minatar")
    sb3 = pytest.importorskip("benchmarks.minatar_sb3")
    out = parent / f"sb3-{algo.lower()}-MinAtar-Breakout-v1-seed0"
    argv = [algo, "--env", "MinAtar/Breakout-v1", "--out", str(out), "--total-steps", "200"]
    argv += ["--checkpoint-every", "100", "--eval-episodes", "1", *flags]
    sb3.main([*argv, "--policy", f"saei.integrations.sb3_simplex:{policy}", "--kwargs", kwargs])
    return out


@pytest.fixture(scope="module")
def td3_run(tmp_path_factory):
    kwargs = '{"learning_starts": 100, "policy_kwargs": {"ent_coef": 0.15}}'
    parent = tmp_path_factory.mktemp("td3")
    return _sb3_run(parent, "TD3", "SimplexTD3Policy", "--simplex-floor", kwargs=kwargs)


@pytest.fixture(scope="module")
def sac_run(tmp_path_factory):
    return _sb3_run(tmp_path_factory.mktemp("sac"), "SAC", "SimplexSACPolicy")


def test_an_sb3_td3_run_gets_the_critic_error_and_the_actor_gradients(td3_run):
    result = diagnosis.diagnose(td3_run, episodes=2, max_steps=500)
    assert result["states"] == sum(result["episode_lengths"])  # Breakout's episodes terminate
    assert result["bias"] == pytest.approx(result["mean_q"] - result["mean_mc_return"])
    assert result["actor_grad_norm"] > 0 and result["dq_dp_tangent_norm"] > 0
    assert 0 < result["policy_entropy"] <= np.log(3) + 1e-6
    assert 0 <= result["near_greedy_frac"] <= 1


@pytest.mark.parametrize("algo", ["TD3", "SAC"])
def test_the_sb3_value_is_the_critics_minimum_and_dq_dp_its_q_table_about_its_mean(
    td3_run, sac_run, algo
):
    import stable_baselines3

    run = {"TD3": td3_run, "SAC": sac_run}[algo]
    model = getattr(stable_baselines3, algo).load(run / "rl_model_200_steps.zip", device="cpu")
    obs = torch.rand(4, *model.observation_space.shape)
    actions = torch.rand(4, 3) * 2 - 1  # SB3's scaled actions, off the simplex as SAC's are
    value, stats = diagnosis._sb3_critic(model, obs, actions)
    with torch.no_grad():
        q1, q2 = model.critic(obs, actions)
        features = model.critic.extract_features(obs, model.critic.features_extractor)
        table = model.critic.q_networks[0](features)  # Q1(s, p) = p . table(s), linear in p
    np.testing.assert_allclose(value, torch.minimum(q1, q2)[:, 0].numpy(), rtol=1e-6)
    tangent = (table - table.mean(-1, keepdim=True)).norm(dim=-1).mean()
    assert stats["dq_dp_tangent_norm"] == pytest.approx(float(tangent), rel=1e-5)
    p = (actions + 1) / 2
    p = p / p.sum(-1, keepdim=True)  # what the env samples from
    assert stats["policy_entropy"] == pytest.approx(float(-(p * p.log()).sum(-1).mean()), rel=1e-5)
    assert stats["actor_grad_norm"] > 0


def test_sacs_returns_add_its_soft_bonus_at_the_actions_it_played(sac_run):
    run = diagnosis._play_sb3(sac_run, episodes=2, max_steps=500)
    steps = sum(run.played.lengths)
    assert run.value.shape == run.bonus.shape == (steps,) and np.all(run.bonus != 0)
    result = diagnosis.diagnose(sac_run, episodes=2, max_steps=500)
    assert result["states"] == steps and result["actor_grad_norm"] > 0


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


def test_an_sb3_run_other_than_td3_ddpg_or_sac_is_one_line(td3_run, tmp_path, capsys):
    dqn = shutil.copytree(td3_run, tmp_path / "sb3-dqn-MinAtar-Breakout-v1-seed0")
    summary = json.loads((dqn / "summary.json").read_text())
    (dqn / "summary.json").write_text(json.dumps(summary | {"algo": "DQN"}))
    message = _refused(capsys, [str(dqn)])
    assert message.endswith(
        "DQN runs are not diagnosed (SB3's TD3, DDPG and SAC through the surrogate are)"
    )


def test_an_sb3_run_not_trained_to_its_end_is_one_line(td3_run, tmp_path, capsys):
    cut = shutil.copytree(td3_run, tmp_path / "sb3-td3-cut")
    (cut / "summary.json").unlink()
    assert "an SB3 run without summary.json (not trained to its end)" in _refused(
        capsys, [str(cut)]
    )
