"""Training loop and CLIs: determinism, checkpoints and resume, errors, eval, plot."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from agents import evaluate as evaluate_cli
from agents import plot as plot_cli
from agents import train as train_cli
from agents.checkpoint import CheckpointError, load_checkpoint
from agents.config import ConfigError, make_config
from agents.loop import Interrupted, Trainer
from agents.rundir import RunDirError

FAST = {
    "env_id": "CartPole-v1",
    "total_steps": 1500,
    "learning_starts": 200,
    "eps_steps": 1000,
    "target_update": 100,
    "checkpoint_every": 500,
}
FLAGS = [
    "--env", "CartPole-v1", "--total-steps", "600", "--learning-starts", "100",
    "--eps-steps", "500", "--checkpoint-every", "200", "--no-progress",
]  # fmt: skip


def _run(algo, out, **kw):
    (summary,) = Trainer(algo, make_config(algo, **{**FAST, **kw}), out, progress=False).run()
    return summary


def _rows(path):
    return Path(path, "metrics.csv").read_text().splitlines()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """One uninterrupted run per algorithm."""
    base = tmp_path_factory.mktemp("ref")
    return {algo: (_run(algo, base / algo), base / algo) for algo in ("psadpg", "dqn")}


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["psadpg", "dqn"])
def test_same_seed_gives_identical_metrics(reference, tmp_path, algo):
    summary, ref = reference[algo]
    _run(algo, tmp_path / "again")
    assert _rows(tmp_path / "again") == _rows(ref)
    rows = _rows(ref)
    header = "step,episode,return,length,mean_return_100,epsilon,loss,actor_loss"
    extra = ",policy_entropy,near_greedy_frac" if algo == "psadpg" else ""
    assert rows[0] == header + extra
    assert len(rows) > 10
    assert summary["total_steps"] == 1500 and summary["complete"]
    _run(algo, tmp_path / "other", seed=1)
    assert _rows(tmp_path / "other") != _rows(ref)


@pytest.mark.slow
def test_summary_json_contents(reference):
    summary, ref = reference["psadpg"]
    saved = json.loads(Path(ref, "summary.json").read_text())
    for key in ("final_mean_return_100", "env_steps_per_s", "wall_time_s", "config", "versions"):
        assert key in saved
    assert saved["seed"] == 0 and saved["config"]["critic"] == "concat"
    assert {"torch", "numpy", "gymnasium"} <= set(saved["versions"])


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["psadpg", "dqn"])
def test_interrupted_and_resumed_run_matches_the_uninterrupted_one(reference, tmp_path, algo):
    _, ref = reference[algo]
    out = tmp_path / "run"
    trainer = Trainer(algo, make_config(algo, **FAST), out, progress=False)
    update = trainer.update
    calls = {"n": 0}

    def interrupting_update(batch):
        calls["n"] += 1
        if calls["n"] == 737:  # mid-episode, between checkpoints
            signal.raise_signal(signal.SIGINT)
        return update(batch)

    trainer.update = interrupting_update
    with pytest.raises(Interrupted) as info:
        trainer.run()
    assert info.value.step == 200 + 737 - 1
    assert load_checkpoint(out / "checkpoint.pt")["loop"]["step"] == info.value.step
    Trainer(algo, None, out, resume=True, progress=False).run()
    assert _rows(out) == _rows(ref)


@pytest.mark.slow
def test_crash_after_checkpoint_resume_drops_then_recomputes_rows(reference, tmp_path):
    _, ref = reference["dqn"]
    out = tmp_path / "run"
    trainer = Trainer("dqn", make_config("dqn", **FAST), out, progress=False)
    update = trainer.update
    calls = {"n": 0}

    def crashing_update(batch):
        calls["n"] += 1
        if calls["n"] == 1000:  # step 1199: last checkpoint at 1000
            raise RuntimeError("power cut")
        return update(batch)

    trainer.update = crashing_update
    with pytest.raises(RuntimeError, match="power cut"):
        trainer.run()
    rows_at_crash = _rows(out)
    steps = [int(r.split(",")[0]) for r in rows_at_crash[1:]]
    assert max(steps) > 1000  # rows after the checkpoint were written
    assert load_checkpoint(out / "checkpoint.pt")["loop"]["step"] == 1000
    Trainer("dqn", None, out, resume=True, progress=False).run()
    rows = _rows(out)
    assert rows == _rows(ref)
    assert len(rows) == len(set(rows))  # no duplicated episode


@pytest.mark.slow
def test_resume_of_a_finished_run_is_a_no_op(reference, tmp_path):
    _, ref = reference["dqn"]
    before = _rows(ref)
    (summary,) = Trainer("dqn", None, ref, resume=True, progress=False).run()
    assert summary["total_steps"] == 1500
    assert _rows(ref) == before


@pytest.mark.slow
def test_cli_train_eval_plot(tmp_path, capsys):
    out = tmp_path / "p"
    assert train_cli.main(["psadpg", *FLAGS, "--critic", "concat", "--out", str(out)]) == 0
    assert "psadpg CartPole-v1 seed 0: 600 steps" in capsys.readouterr().out
    assert json.loads((out / "summary.json").read_text())["config"]["critic"] == "concat"
    for mode in ("greedy", "sample"):
        assert evaluate_cli.main([str(out), "--episodes", "3", "--mode", mode]) == 0
        result = json.loads((out / f"eval_{mode}.json").read_text())
        assert result["episodes"] == 3 and len(result["returns"]) == 3
    assert "mean return" in capsys.readouterr().out
    out2 = tmp_path / "d"
    assert (
        train_cli.main(["dqn", *FLAGS, "--seed", "1", "--double", "true", "--out", str(out2)]) == 0
    )
    assert evaluate_cli.main([str(out2), "--episodes", "2"]) == 0
    png = tmp_path / "curves.png"
    assert plot_cli.main([str(out), str(out2), "--out", str(png)]) == 0
    assert png.stat().st_size > 1000
    assert plot_cli.main([str(tmp_path / "nothing"), "--out", str(png)]) == 2
    assert "no metrics.csv" in capsys.readouterr().err


def _cli_error(capsys, argv, match, module=train_cli):
    assert module.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert match in err, err
    return err


def test_cli_unknown_env_id(tmp_path, capsys):
    out = tmp_path / "x"
    _cli_error(
        capsys, ["dqn", "--env", "NoSuchEnv-v9", "--out", str(out)], "unknown environment id"
    )
    assert not out.exists()


def test_cli_non_discrete_env(tmp_path, capsys):
    out = tmp_path / "x"
    _cli_error(capsys, ["psadpg", "--env", "Pendulum-v1", "--out", str(out)], "need a Discrete")
    assert not out.exists()


def test_cli_bad_hyperparameter(tmp_path, capsys):
    _cli_error(capsys, ["dqn", "--gamma", "2", "--out", str(tmp_path / "x")], "gamma must be in")


def test_an_unknown_compile_mode_is_refused_before_anything_is_built(tmp_path, capsys):
    with pytest.raises(ConfigError, match=r"compile must be one of \('none', 'optimizer'"):
        Trainer("dqn", make_config("dqn"), tmp_path / "run", compile=True)  # type: ignore[arg-type]
    assert not (tmp_path / "run").exists()
    with pytest.raises(SystemExit) as exit_info:
        train_cli.main(["dqn", "--compile", "true", "--out", str(tmp_path / "run")])
    assert exit_info.value.code == 2
    assert "--compile: invalid choice: 'true'" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_cli_missing_checkpoint(tmp_path, capsys):
    _cli_error(capsys, ["dqn", "--resume", "--out", str(tmp_path)], "no run to resume in")
    _cli_error(capsys, [str(tmp_path)], "no checkpoint at", module=evaluate_cli)


def test_cli_corrupt_checkpoint_is_left_untouched(tmp_path, capsys):
    (tmp_path / "checkpoint.pt").write_bytes(b"not a checkpoint")
    (tmp_path / "metrics.csv").write_text("step\n")
    _cli_error(capsys, ["dqn", "--resume", "--out", str(tmp_path)], "cannot read checkpoint")
    _cli_error(capsys, [str(tmp_path)], "cannot read checkpoint", module=evaluate_cli)
    assert (tmp_path / "checkpoint.pt").read_bytes() == b"not a checkpoint"
    assert (tmp_path / "metrics.csv").read_text() == "step\n"


@pytest.mark.slow
def test_cli_checkpoint_from_the_other_algorithm(reference, capsys):
    _, ref = reference["psadpg"]
    before = (ref / "checkpoint.pt").read_bytes(), _rows(ref)
    _cli_error(capsys, ["dqn", "--resume", "--out", str(ref)], "was written by psadpg, not dqn")
    assert ((ref / "checkpoint.pt").read_bytes(), _rows(ref)) == before


@pytest.mark.slow
def test_cli_refuses_to_overwrite_a_run(reference, capsys):
    _, ref = reference["dqn"]
    before = _rows(ref)
    _cli_error(capsys, ["dqn", *FLAGS, "--out", str(ref)], "already holds a run")
    assert _rows(ref) == before
    with pytest.raises(RunDirError):
        Trainer("dqn", make_config("dqn", **FAST), ref)
    with pytest.raises(CheckpointError, match="metrics.csv is missing"):
        (ref / "metrics.csv").rename(ref / "m.bak")
        try:
            Trainer("dqn", None, ref, resume=True)
        finally:
            (ref / "m.bak").rename(ref / "metrics.csv")


@pytest.mark.slow
def test_sigterm_saves_a_checkpoint_and_resume_finishes(tmp_path):
    out = tmp_path / "run"
    argv = [sys.executable, "-m", "agents.train", "dqn", *FLAGS[:-1], "--out", str(out)]
    argv[argv.index("600")] = "200000"
    proc = subprocess.Popen(argv, stderr=subprocess.PIPE, text=True, cwd=Path(__file__).parents[1])
    deadline = time.time() + 60
    while time.time() < deadline and not (out / "checkpoint.pt").exists():
        time.sleep(0.1)
    os.kill(proc.pid, signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "checkpoint saved" in err and "--resume" in err
    step = load_checkpoint(out / "checkpoint.pt")["loop"]["step"]
    assert 200 <= step < 200000


@pytest.mark.slow
def test_progress_bar_shows_steps_rate_mean_return_and_epsilon(tmp_path, capsys):
    cfg = make_config("dqn", **{**FAST, "total_steps": 400, "checkpoint_every": 0})
    Trainer("dqn", cfg, tmp_path / "run", progress=True).run()
    err = capsys.readouterr().err
    assert "400/400" in err and "step/s" in err
    assert "mean100=" in err and "eps=" in err


def test_console_entry_points_are_the_mains():
    import tomllib

    scripts = tomllib.loads(Path(__file__).parents[1].joinpath("pyproject.toml").read_text())
    scripts = scripts["project"]["scripts"]
    assert scripts == {
        "saei-train": "agents.train:main",
        "saei-eval": "agents.evaluate:main",
        "saei-plot": "agents.plot:main",
    }
    assert callable(train_cli.main) and callable(evaluate_cli.main) and callable(plot_cli.main)


@pytest.mark.slow
def test_default_run_directory_and_learning_curve(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = ["dqn", *FLAGS]
    assert train_cli.main(argv) == 0
    run = tmp_path / "runs" / "dqn-CartPole-v1-seed0"
    for name in ("metrics.csv", "summary.json", "checkpoint.pt", "learning_curve.png"):
        assert (run / name).is_file(), name
