"""Bad input to saei-train / saei-eval, each refused with one line (issues 9 and 23)."""

import os
import signal
import sys
import types
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents import evaluate as evaluate_cli
from agents import train as train_cli
from agents.config import REGISTRY, make_config
from agents.envs import register_minatar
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
    _error(capsys, ["dqn", *QUICK, "--out", str(ro / "run")], "cannot")
    assert not (ro / "run").exists()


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


# --- issue 23: saei-train's bad input, each refused with one line before anything is touched ---


def _old_run(path):
    """A directory holding a run's files (what --overwrite would remove)."""
    path.mkdir(parents=True)
    files = {"metrics.csv": b"step,episode,return,length\n1,1,1.0,1\n", "checkpoint.pt": b"old"}
    for name, data in files.items():
        (path / name).write_bytes(data)
    return files


def _same_files(path, files):
    return {p.name: p.read_bytes() for p in path.iterdir() if p.name in files} == files


@pytest.mark.parametrize(
    ("seeds", "match"),
    [
        (["0", "-1"], "seed must be in [0, 2**32), got -1"),
        (["0", str(2**32)], f"seed must be in [0, 2**32), got {2**32}"),
        (["1", "1"], "seeds must be distinct, got [1, 1]"),
    ],
    ids=["negative", "2**32", "twice"],
)
@pytest.mark.parametrize("resume", [False, True], ids=["fresh", "resume"])
def test_every_seed_of_seeds_is_checked_before_anything_is_built(
    tmp_path, capsys, seeds, match, resume
):
    out = tmp_path / "runs"
    argv = ["dqn", *QUICK, "--out", str(out), "--seeds", *seeds, *(["--resume"] if resume else [])]
    _error(capsys, argv, match)
    assert not out.exists()


def test_tensorboard_missing_is_refused_before_overwrite_clears_the_old_run(
    tmp_path, capsys, monkeypatch
):
    out, tb = tmp_path / "run", tmp_path / "tb"
    files = _old_run(out)
    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", None)  # not installed
    argv = ["dqn", *QUICK, "--overwrite", "--out", str(out), "--tensorboard", str(tb)]
    _error(capsys, argv, 'needs TensorBoard: pip install -e ".[tensorboard]"')
    assert _same_files(out, files) and not tb.exists()


def test_a_name_too_long_for_the_file_system_is_one_line(tmp_path, capsys):
    long = "x" * 300
    for out in (tmp_path / long, tmp_path / "missing" / long):
        _error(capsys, ["dqn", *QUICK, "--out", str(out)], "too long")
        assert not (tmp_path / "missing").exists()
    run = tmp_path / "run"
    files = _old_run(run)
    for tb in (tmp_path / long, tmp_path / "missing" / long / "tb"):
        argv = ["dqn", *QUICK, "--overwrite", "--out", str(run), "--tensorboard", str(tb)]
        _error(capsys, argv, "too long" if tb.parent == tmp_path else "longer than the 255 bytes")
        assert _same_files(run, files)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_tensorboard_under_a_file_is_refused_before_the_run_is_touched(tmp_path, capsys):
    run, blocker = tmp_path / "run", tmp_path / "file"
    files = _old_run(run)
    blocker.write_text("x")
    argv = ["dqn", *QUICK, "--overwrite", "--out", str(run), "--tensorboard", str(blocker)]
    _error(capsys, argv, f"--tensorboard {blocker}: {blocker} is a file, not a directory")
    _error(capsys, [*argv[:-1], str(blocker / "tb")], "not a directory")
    assert _same_files(run, files) and blocker.read_text() == "x"


class _Fixed(gym.Env):
    """A one-step env with the observation space it is given and two actions."""

    action_space = gym.spaces.Discrete(2)

    def __init__(self, observation_space):
        self.observation_space = observation_space

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, True, False, {}


UNUSABLE = {
    "test/NoModule-v0": ({"entry_point": "no_such_module:Env"}, "No module named 'no_such_module'"),
    "test/TupleObs-v0": (
        {"observation_space": gym.spaces.Tuple((gym.spaces.Discrete(2), gym.spaces.Discrete(3)))},
        "has observation space Tuple(Discrete(2), Discrete(3)); the agents need a Box or Discrete",
    ),
    "test/TinyFrames-v0": (
        {"observation_space": gym.spaces.Box(0, 1, (2, 2, 2), np.float32)},
        "frames are smaller than the 3x3 kernel of the conv encoder",
    ),
}


@pytest.fixture
def unusable_env_ids():
    for env_id, (kwargs, _) in UNUSABLE.items():
        entry_point = kwargs.get("entry_point", _Fixed)
        space = {k: v for k, v in kwargs.items() if k != "entry_point"}
        gym.register(env_id, entry_point=entry_point, kwargs=space)
    yield
    for env_id in UNUSABLE:
        gym.registry.pop(env_id)


@pytest.mark.parametrize("env_id", UNUSABLE)
@pytest.mark.parametrize("algo", ["psadpg", "dqn"])
def test_envs_the_trainer_cannot_use_are_one_line(tmp_path, capsys, unusable_env_ids, algo, env_id):
    out = tmp_path / "run"
    _error(capsys, [algo, "--env", env_id, "--out", str(out), "--no-progress"], UNUSABLE[env_id][1])
    assert not out.exists()


CURVE_ARGV = ["dqn", "--seeds", "0", "1", "--no-progress", "--env", "CartPole-v1"]


def test_the_curve_of_all_seeds_is_not_announced_when_it_was_not_drawn(tmp_path, capsys):
    assert train_cli.main([*CURVE_ARGV, "--total-steps", "5", "--out", str(tmp_path)]) == 0
    assert "learning curve" not in capsys.readouterr().out  # no episode ended: nothing to draw
    assert not (tmp_path / "dqn-CartPole-v1.png").exists()


@pytest.mark.slow
def test_the_curve_of_all_seeds_is_announced_where_it_was_drawn(tmp_path, capsys):
    assert train_cli.main([*CURVE_ARGV, "--total-steps", "100", "--out", str(tmp_path)]) == 0
    combined = tmp_path / "dqn-CartPole-v1.png"
    assert f"learning curve of all seeds -> {combined}" in capsys.readouterr().out
    assert combined.stat().st_size > 1000


def test_torch_threads_has_an_upper_bound(tmp_path, capsys):
    out = tmp_path / "run"
    _error(capsys, ["dqn", "--torch-threads", "100000", "--out", str(out)],
           "torch_threads must be <= 256, got 100000")  # fmt: skip
    assert not out.exists()
    assert make_config("dqn", torch_threads=256).torch_threads == 256


@pytest.mark.parametrize("flag", ["--out", "--tensorboard"])
def test_an_empty_path_is_refused_not_taken_as_the_current_directory(
    tmp_path, capsys, monkeypatch, flag
):
    monkeypatch.chdir(tmp_path)
    files = _old_run(tmp_path / "here")
    monkeypatch.chdir(tmp_path / "here")
    with pytest.raises(SystemExit) as exit_info:
        train_cli.main(["dqn", *QUICK, "--overwrite", flag, ""])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"argument {flag}: expected a directory, got ''" in err
    assert sorted(p.name for p in Path.cwd().iterdir()) == sorted(files)
    assert _same_files(Path.cwd(), files)


@pytest.fixture
def minatar_import_hit_by_ctrl_c(tmp_path, monkeypatch):
    """A ``minatar`` package whose ``minatar.gym`` import gets a Ctrl-C and swallows it.

    As the real one does: it imports seaborn (slow) inside a bare ``except:``.
    """
    (tmp_path / "gym.py").write_text(
        "import os, signal, time\n"
        "try:\n"
        "    os.kill(os.getpid(), signal.SIGINT)\n"
        "    time.sleep(0.01)\n"
        "except:\n"
        "    pass\n"
        "def register_envs():\n"
        "    raise AssertionError('went on after the Ctrl-C')\n"
    )
    package = types.ModuleType("minatar")
    package.__path__ = [str(tmp_path)]
    monkeypatch.setitem(sys.modules, "minatar", package)
    monkeypatch.setitem(sys.modules, "minatar.gym", None)
    del sys.modules["minatar.gym"]  # imported afresh; teardown puts back what was there


def test_ctrl_c_during_the_minatar_import_stops_the_run(
    tmp_path, capsys, minatar_import_hit_by_ctrl_c
):
    handler = signal.getsignal(signal.SIGINT)
    with pytest.raises(KeyboardInterrupt):
        register_minatar()
    assert signal.getsignal(signal.SIGINT) is handler
    del sys.modules["minatar.gym"]
    out = tmp_path / "run"
    assert train_cli.main(["dqn", "--env", "MinAtar/Breakout-v1", "--out", str(out)]) == 130
    err = capsys.readouterr().err.strip()
    assert err == "saei-train: interrupted by signal 2 before training started"
    assert not out.exists()


def test_the_cli_trains_what_the_registry_holds(monkeypatch):
    monkeypatch.setitem(REGISTRY, "dqn-copy", REGISTRY["dqn"])
    args = train_cli.build_parser().parse_args(["dqn-copy", "--double", "true"])
    assert args.algo == "dqn-copy"
    assert train_cli.resolve_config("dqn-copy", {"double": True}).double
