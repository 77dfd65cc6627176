"""Issue 9's failures of saei-train / saei-eval, each refused with one line (regressions)."""

import os
import signal
from pathlib import Path

import numpy as np
import pytest
import torch

from agents import evaluate as evaluate_cli
from agents import train as train_cli
from agents.config import make_config
from agents.evaluate import evaluate
from agents.loop import Trainer
from agents.rundir import RunDirLocked

QUICK = ["--env", "CartPole-v1", "--total-steps", "300", "--learning-starts", "100"]
QUICK += ["--checkpoint-every", "100", "--no-progress"]


def _error(capsys, argv, match, module=train_cli):
    assert module.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert match in err, err
    return err


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("done") / "run"
    assert train_cli.main(["psadpg", *QUICK, "--out", str(out)]) == 0
    return out


def test_a_second_run_into_a_directory_in_use_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    first = Trainer("dqn", make_config("dqn", env_id="CartPole-v1", total_steps=200), out)
    with pytest.raises(RunDirLocked, match="already claimed by this process"):
        Trainer("dqn", make_config("dqn", env_id="CartPole-v1", total_steps=200), out)
    _error(capsys, ["dqn", *QUICK, "--out", str(out)], "already claimed")
    first.run()  # the first run is untouched by the refusals and releases its lock
    assert not (out / ".saei.lock").exists()
    assert (out / "metrics.csv").read_text().count("\n") > 3


@pytest.mark.slow
def test_eval_honours_the_action_mask_training_honoured(tmp_path):
    out = tmp_path / "taxi"
    argv = ["psadpg", "--env", "Taxi-v4", "--total-steps", "1500", "--learning-starts", "200"]
    assert train_cli.main([*argv, "--out", str(out), "--no-progress"]) == 0
    for mode in ("greedy", "sample"):
        result = evaluate(out, episodes=2, mode=mode)
        # masked actions (illegal pick-up/drop-off: -10 each) are never taken: >= -1 per step
        assert all(r >= -length for r, length in zip(result["returns"], [200, 200], strict=True))
        assert result["mean_return"] > -400


@pytest.mark.parametrize("flag", ["--lr", "--actor-lr", "--gamma", "--tau", "--grad-clip"])
@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_non_finite_float_flags_are_refused_before_anything_is_built(tmp_path, capsys, flag, value):
    out = tmp_path / "x"
    _error(capsys, ["psadpg", f"{flag}={value}", "--out", str(out)], "must be a finite number")
    assert not out.exists()


def test_a_run_killed_before_its_first_checkpoint_can_be_overwritten(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "metrics.csv").write_text("step,episode,return,length\n1,1,1.0,1\n")
    _error(capsys, ["dqn", "--resume", "--out", str(out)], "--overwrite")
    _error(capsys, ["dqn", *QUICK, "--out", str(out)], "--overwrite")
    assert train_cli.main(["dqn", *QUICK, "--overwrite", "--out", str(out)]) == 0
    assert "removing" in capsys.readouterr().err
    assert (out / "checkpoint.pt").is_file()
    assert (out / "metrics.csv").read_text().startswith("step,episode,return,length,mean")


def test_out_naming_a_file_or_a_path_under_a_file(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    _error(capsys, ["dqn", *QUICK, "--out", str(f)], "is a file")
    _error(capsys, ["dqn", *QUICK, "--out", str(f / "sub")], "is a file")
    _error(capsys, ["dqn", "--resume", "--out", str(f / "sub")], "no run to resume")
    assert f.read_text() == "x"


def test_read_only_output_location_is_refused_before_building(tmp_path, capsys, monkeypatch):
    ro = tmp_path / "ro"
    ro.mkdir()
    real_access = os.access
    monkeypatch.setattr(
        os, "access", lambda p, m, **kw: False if str(p).startswith(str(ro)) else real_access(p, m)
    )
    built = []
    monkeypatch.setattr("agents.loop.make_task_env", lambda *a, **k: built.append(1))
    _error(capsys, ["dqn", *QUICK, "--out", str(ro / "run")], "cannot")
    assert not built and not (ro / "run").exists()


def test_eval_prints_the_result_before_failing_to_write_it(finished_run, capsys, monkeypatch):
    def refuse(path, data):
        raise PermissionError(13, "Permission denied", str(path))

    monkeypatch.setattr(evaluate_cli, "atomic_write_bytes", refuse)
    assert evaluate_cli.main([str(finished_run), "--episodes", "2"]) == 2
    captured = capsys.readouterr()
    assert "mean return" in captured.out
    assert captured.err.strip().startswith("saei-eval: error: could not write")
    assert "Permission denied" in captured.err


def _damaged(finished_run, tmp_path, change):
    ck = torch.load(finished_run / "checkpoint.pt", weights_only=False)
    change(ck)
    out = tmp_path / "damaged"
    out.mkdir()
    torch.save(ck, out / "checkpoint.pt")
    (out / "metrics.csv").write_bytes((finished_run / "metrics.csv").read_bytes())
    return out


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (lambda ck: ck.update(env=b"garbage"), "its env cannot be restored"),
        (lambda ck: ck.pop("loop"), "is damaged: no loop"),
        (lambda ck: ck.pop("algo"), "is damaged: no algo"),
        (lambda ck: ck["config"].update(colour="red"), "unknown settings: colour"),
        (lambda ck: ck["config"].pop("lr"), "lacks settings: lr"),
        (lambda ck: ck["config"].update(lr=float("nan")), "lr must be a finite number"),
    ],
    ids=["env", "loop", "algo", "unknown-key", "missing-key", "bad-value"],
)
def test_damaged_checkpoints_are_one_line_and_left_as_they_are(
    finished_run, tmp_path, capsys, change, match
):
    out = _damaged(finished_run, tmp_path, change)
    before = (out / "checkpoint.pt").read_bytes(), (out / "metrics.csv").read_bytes()
    _error(capsys, ["psadpg", "--resume", "--out", str(out)], match)
    if "env" not in match:  # eval never unpickles the env
        _error(capsys, [str(out)], match, module=evaluate_cli)
    assert ((out / "checkpoint.pt").read_bytes(), (out / "metrics.csv").read_bytes()) == before


def test_eval_bad_seed_and_episodes(finished_run, capsys):
    _error(capsys, [str(finished_run), "--seed", "-1"], "seed must be in", module=evaluate_cli)
    _error(capsys, [str(finished_run), "--episodes", "0"], "episodes must be", module=evaluate_cli)
    _error(capsys, [str(finished_run), "--max-steps", "0"], "max_steps must be >= 1, got 0",
           module=evaluate_cli)  # fmt: skip


def test_eval_cuts_episodes_at_max_steps(finished_run, capsys):
    """An env without a time limit of its own cannot hang the evaluation."""
    result = evaluate_cli.evaluate(finished_run, episodes=3, max_steps=5)  # CartPole lasts > 5
    assert (result["max_steps"], result["mean_length"], result["cut_episodes"]) == (5, 5.0, 3)
    assert evaluate_cli.evaluate(finished_run, episodes=3)["cut_episodes"] == 0
    assert evaluate_cli.main([str(finished_run), "--episodes", "2", "--max-steps", "3"]) == 0
    assert "(2 cut at 3 steps)" in capsys.readouterr().out


def test_huge_seed_and_replay_are_refused_with_reasons(tmp_path, capsys):
    _error(capsys, ["dqn", "--seed", "99999999999999999999999", "--out", str(tmp_path / "a")],
           "seed must be in [0, 2**32)")  # fmt: skip
    _error(capsys, ["dqn", "--buffer-size", "100000000000", "--out", str(tmp_path / "b")],
           "GB available")  # fmt: skip
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_bugs_are_not_reported_as_bad_input(tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise ValueError("a bug, not bad input")

    monkeypatch.setattr("agents.loop.Trainer.run", broken)
    with pytest.raises(ValueError, match="a bug"):
        train_cli.main(["dqn", *QUICK, "--out", str(tmp_path / "run")])


@pytest.mark.slow
def test_sigint_then_sigterm_reports_and_exits_with_the_first(tmp_path):
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    argv = [sys.executable, "-m", "agents.train", "dqn", *QUICK, "--out", str(out)]
    argv[argv.index("300")] = "200000"
    proc = subprocess.Popen(argv, stderr=subprocess.PIPE, text=True, cwd=Path(__file__).parents[1])
    deadline = time.time() + 60
    while time.time() < deadline and not (out / "checkpoint.pt").exists():
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    time.sleep(0.01)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGINT, err
    assert "signal 2" in err
    assert np.isfinite(float((out / "metrics.csv").read_text().splitlines()[-1].split(",")[2]))
