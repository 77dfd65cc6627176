"""saei-eval: its evaluation loop, its default seed, and bad run directories (issue 23)."""

import gymnasium as gym
import pytest
import torch

from agents import evaluate as evaluate_cli
from agents import train as train_cli
from agents.evaluate import ActionCounts, evaluate

QUICK = ["--env", "CartPole-v1", "--total-steps", "300", "--learning-starts", "100"]
QUICK += ["--checkpoint-every", "100", "--no-progress"]


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval") / "psadpg-CartPole-v1-seed0"
    assert train_cli.main(["psadpg", *QUICK, "--out", str(out)]) == 0
    return out


def _error(capsys, argv, match):
    assert evaluate_cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert match in err, err
    return err


def _changed(finished_run, tmp_path, change):
    ckpt = torch.load(finished_run / "checkpoint.pt", weights_only=False)
    change(ckpt)
    out = tmp_path / "changed"
    out.mkdir()
    torch.save(ckpt, out / "checkpoint.pt")
    return out


def test_episode_k_is_reset_with_seed_plus_k(finished_run):
    together = evaluate(finished_run, episodes=3, seed=40)["returns"]
    alone = [evaluate(finished_run, episodes=1, seed=40 + k)["returns"][0] for k in range(3)]
    assert together == alone


@pytest.mark.parametrize("algo", ["psadpg", "dqn"])
def test_the_result_counts_the_task_actions_of_every_step(finished_run, tmp_path, algo):
    run = finished_run
    if algo == "dqn":  # DQN acts on the task env itself, PSADPG through the surrogate
        run = tmp_path / "dqn-CartPole-v1-seed0"
        assert train_cli.main(["dqn", *QUICK, "--out", str(run)]) == 0
    result = evaluate(run, episodes=3, seed=40, mode="sample")
    assert len(result["action_counts"]) == 2  # CartPole's two actions
    assert sum(result["action_counts"]) == round(result["mean_length"] * 3)


class _Shifted(gym.Env):
    """One-step episodes, actions -1, 0 and 1."""

    action_space = gym.spaces.Discrete(3, start=-1)
    observation_space = gym.spaces.Discrete(1)

    def reset(self, *, seed=None, options=None):
        return 0, {}

    def step(self, action):
        return 0, float(action), True, False, {}


def test_action_counts_counts_from_the_spaces_start_and_refuses_other_spaces():
    env = ActionCounts(_Shifted())
    for action in (-1, 1, 1):
        env.reset()
        env.step(action)
    assert env.counts.tolist() == [1, 0, 2]
    with pytest.raises(ValueError, match="2 is not an action of Discrete"):
        env.step(2)
    with gym.make("Pendulum-v1") as box:
        with pytest.raises(TypeError, match="needs a Discrete action space, got Box"):
            ActionCounts(box)


def test_the_default_seed_of_a_run_trained_near_2_32_stays_a_seed(finished_run, tmp_path):
    out = _changed(finished_run, tmp_path, lambda ck: ck["config"].update(seed=2**32 - 1))
    result = evaluate(out, episodes=2)
    assert result["seed"] == 10_000  # 10000 + (2**32 - 1) * 2, wrapped below 2**32 - 1
    assert len(result["returns"]) == 2
    assert evaluate(finished_run, episodes=2)["seed"] == 10_000  # trained with seed 0


def test_runs_of_neighbouring_seeds_are_scored_on_different_episodes(finished_run, tmp_path):
    other = _changed(finished_run, tmp_path, lambda ck: ck["config"].update(seed=1))
    first, second = (evaluate(run, episodes=3)["seed"] for run in (finished_run, other))
    assert set(range(first, first + 3)).isdisjoint(range(second, second + 3))


def test_a_seed_whose_episodes_pass_2_32_is_refused(finished_run, capsys):
    argv = [str(finished_run), "--episodes", "2", "--seed", str(2**32 - 1)]
    _error(capsys, argv, f"seed must be in [0, 2**32 - episodes] = [0, {2**32 - 2}]")
    assert not (finished_run / "eval_greedy.json").exists()


def test_a_path_too_long_for_the_os_is_one_line(tmp_path, capsys):
    _error(capsys, [str(tmp_path / ("x" * 300))], "file name too long")


def test_a_checkpoint_that_is_a_directory_is_one_line(tmp_path, capsys):
    (tmp_path / "run" / "checkpoint.pt").mkdir(parents=True)
    _error(capsys, [str(tmp_path / "run")], "checkpoint.pt is a directory, not a checkpoint file")
    assert not (tmp_path / "run" / "eval_greedy.json").exists()


def test_a_batch_parent_directory_names_its_seed_directories(tmp_path, capsys):
    for name in ("psadpg-CartPole-v1-seed1", "psadpg-CartPole-v1-seed0", "notes"):
        (tmp_path / name).mkdir()
    err = _error(capsys, [str(tmp_path)], "holds the runs of a batch; evaluate one at a time:")
    seeds = f"{tmp_path}/psadpg-CartPole-v1-seed0 {tmp_path}/psadpg-CartPole-v1-seed1"
    assert err.endswith(seeds)
    assert list(tmp_path.glob("eval_*.json")) == []


def test_weights_that_do_not_fit_their_config_are_one_line(finished_run, tmp_path, capsys):
    out = _changed(finished_run, tmp_path, lambda ck: ck["config"].update(hidden=32))
    err = _error(capsys, [str(out)], "does not fit its own config: Error(s) in loading")
    assert "size mismatch for" in err and "more)" in err
