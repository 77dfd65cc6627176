"""K seeds in one process: independence from the seed trained alone, resume, devices, logging."""

import csv
import json
import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from agents import train as train_cli
from agents.checkpoint import load_checkpoint
from agents.config import make_config
from agents.loop import DeviceError, Interrupted, Trainer, resolve_device

FAST = {
    "env_id": "CartPole-v1",
    "total_steps": 1200,
    "learning_starts": 300,
    "eps_steps": 1000,
    "target_update": 100,
    "checkpoint_every": 400,
}
pytestmark = pytest.mark.slow  # every test here trains

#: Measured over this run: DQN's losses are bit-identical, PSADPG's differ by at
#: most 2.6e-7 relative (parameters by 4.9e-7) after 900 updates. metrics.csv keeps
#: 6 significant digits, so values that close may round a step (up to 1e-5) apart.
LOSS_RTOL = 3e-5


def _rows(run):
    with open(Path(run, "metrics.csv"), newline="") as f:
        return list(csv.DictReader(f))


def _train(algo, dirs, seeds, **kw):
    cfg = make_config(algo, **{**FAST, **kw})
    return Trainer(algo, cfg, dirs, seeds=seeds, progress=False).run()


@pytest.mark.parametrize("algo", ["psadpg", "dqn"])
def test_a_seed_in_a_batch_trains_as_the_seed_alone(tmp_path, algo):
    batch = [tmp_path / f"b{s}" for s in (3, 5, 8)]
    _train(algo, batch, [3, 5, 8])
    _train(algo, [tmp_path / "alone"], [5])
    together, alone = _rows(tmp_path / "b5"), _rows(tmp_path / "alone")
    assert len(together) == len(alone) > 20
    for a, b in zip(together, alone, strict=True):
        # env, sampling and exploration streams are the seed's own: identical episodes
        for key in ("step", "episode", "return", "length", "mean_return_100", "epsilon"):
            assert a[key] == b[key], (key, a, b)
        for key in ("loss", "actor_loss"):
            if int(a["step"]) <= FAST["learning_starts"]:
                assert a[key] == b[key] == ""  # before the first update: byte for byte
            elif a[key]:
                assert float(a[key]) == pytest.approx(float(b[key]), rel=LOSS_RTOL)
    assert together != _rows(tmp_path / "b3")


@pytest.mark.parametrize("algo", ["psadpg", "dqn"])
def test_an_interrupted_batch_resumes_bit_for_bit(tmp_path, algo):
    ref = [tmp_path / "ref0", tmp_path / "ref1"]
    _train(algo, ref, [0, 1])
    out = [tmp_path / "run0", tmp_path / "run1"]
    trainer = Trainer(algo, make_config(algo, **FAST), out, seeds=[0, 1], progress=False)
    update, calls = trainer.update, {"n": 0}

    def interrupting_update(batch):
        calls["n"] += 1
        if calls["n"] == 537:  # between checkpoints
            signal.raise_signal(signal.SIGINT)
            signal.raise_signal(signal.SIGTERM)  # a second signal: the first is reported
        return update(batch)

    trainer.update = interrupting_update
    with pytest.raises(Interrupted) as info:
        trainer.run()
    assert info.value.signum == signal.SIGINT and "signal 2" in str(info.value)
    assert {load_checkpoint(d / "checkpoint.pt")["loop"]["step"] for d in out} == {info.value.step}
    summaries = Trainer(algo, None, out, resume=True, progress=False).run()
    assert [s["seed"] for s in summaries] == [0, 1]
    for a, b in zip(out, ref, strict=True):
        assert _rows(a) == _rows(b)
    # one segment per invocation, contiguous, their times adding up to the run's
    first, second = summaries[0]["segments"]
    assert (first["from_step"], first["to_step"]) == (0, info.value.step)
    assert (second["from_step"], second["to_step"]) == (info.value.step, FAST["total_steps"])
    assert {first["compile"], second["compile"]} == {"none"} and second["seeds_in_batch"] == 2
    total = first["wall_time_s"] + second["wall_time_s"]
    assert total == pytest.approx(summaries[0]["wall_time_s"])
    again = Trainer(algo, None, out, resume=True, progress=False).run()  # finished: no new segment
    spans = [(seg["from_step"], seg["to_step"]) for seg in again[0]["segments"]]
    assert spans == [(0, info.value.step), (info.value.step, FAST["total_steps"])]


def test_checkpoints_of_a_batch_are_one_per_seed_and_load_alone(tmp_path):
    dirs = [tmp_path / "s0", tmp_path / "s1"]
    summaries = _train("psadpg", dirs, [0, 1], total_steps=400, learning_starts=100)
    for d, s in zip(dirs, summaries, strict=True):
        ck = load_checkpoint(d / "checkpoint.pt")
        assert ck["config"].seed == s["seed"]
        assert ck["agent"]["modules"]["actor"]["fc.weight"].shape[0] == 1
        saved = json.loads((d / "summary.json").read_text())
        assert saved["seeds_in_batch"] == 2 and saved["device"] == "cpu"


def test_resuming_seeds_at_different_steps_is_refused(tmp_path):
    _train("dqn", [tmp_path / "a"], [0], total_steps=400)
    _train("dqn", [tmp_path / "b"], [1], total_steps=800)
    with pytest.raises(ValueError, match="different steps \\[400, 800\\]"):
        Trainer("dqn", None, [tmp_path / "a", tmp_path / "b"], resume=True)


def test_cli_seeds_write_one_directory_per_seed_and_a_combined_curve(tmp_path, capsys):
    argv = ["dqn", "--env", "CartPole-v1", "--total-steps", "500", "--learning-starts", "100"]
    argv += ["--seeds", "0", "1", "--out", str(tmp_path), "--no-progress"]
    assert train_cli.main(argv) == 0
    out = capsys.readouterr().out
    assert "seed 0: 500 steps" in out and "seed 1: 500 steps" in out
    for s in (0, 1):
        run = tmp_path / f"dqn-CartPole-v1-seed{s}"
        assert {p.name for p in run.iterdir()} >= {"metrics.csv", "summary.json", "checkpoint.pt"}
    assert (tmp_path / "dqn-CartPole-v1.png").is_file()
    argv[argv.index("500")] = "700"
    argv[argv.index("100")] = "200"
    assert train_cli.main([*argv, "--resume"]) == 0  # --total-steps extends the runs
    captured = capsys.readouterr()
    assert "ignoring --learning-starts" in captured.err and "total-steps" not in captured.err
    assert "seed 0: 700 steps" in captured.out and "seed 1: 700 steps" in captured.out


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the machine without CUDA")
def test_cuda_without_cuda_is_one_line_and_no_run_directory(tmp_path, capsys):
    out = tmp_path / "x"
    assert train_cli.main(["dqn", "--device", "cuda", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        "saei-train: error: --device cuda: CUDA is not available on this machine "
        "(torch sees no GPU)"
    )
    assert not out.exists()
    assert resolve_device("auto") == torch.device("cpu")
    with pytest.raises(DeviceError, match="device must be one of"):
        resolve_device("tpu")


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_training_on_cuda_and_evaluating_on_the_cpu(tmp_path):
    from agents.evaluate import evaluate

    cfg = make_config("psadpg", **{**FAST, "total_steps": 600})
    Trainer("psadpg", cfg, tmp_path / "run", device="cuda", progress=False).run()
    assert evaluate(tmp_path / "run", episodes=2)["episodes"] == 2


def test_tensorboard_logs_cleanrl_names(tmp_path):
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    cfg = make_config("psadpg", **{**FAST, "total_steps": 500, "learning_starts": 100})
    Trainer("psadpg", cfg, tmp_path / "run", progress=False, tensorboard=tmp_path / "tb").run()
    events = EventAccumulator(str(tmp_path / "tb" / "run"))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert {"charts/episodic_return", "charts/episodic_length", "charts/epsilon"} <= tags
    assert {"losses/td_loss", "losses/actor_loss"} <= tags


@pytest.mark.slow
def test_signals_during_the_compiled_update_stop_the_run_with_its_checkpoint(tmp_path):
    """A storm of SIGTERMs while the one graph runs 1000 times: each may land inside it."""
    cfg = make_config("dqn", **{**FAST, "total_steps": 100_000, "learning_starts": 100})
    out = tmp_path / "run"
    trainer = Trainer("dqn", cfg, out, progress=False, compile="update")
    update, updates, storm, done = trainer.update, [0], threading.Event(), threading.Event()

    def update_in_a_storm(batch):
        updates[0] += 1
        if updates[0] == 3:  # past the first call, which compiles
            storm.set()
            for _ in range(1000):
                update(batch)
        return update(batch)

    def send_signals():
        storm.wait()
        while not done.is_set():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.0002)

    trainer.update = update_in_a_storm
    late = {}  # the signals that come after the run gave SIGTERM back
    previous = signal.signal(signal.SIGTERM, late.__setitem__)
    sender, switch = threading.Thread(target=send_signals), sys.getswitchinterval()
    sys.setswitchinterval(1e-5)  # the sender gets the GIL, and sends, between many more bytecodes
    sender.start()
    try:
        with pytest.raises(Interrupted) as info:
            trainer.run()
    finally:
        storm.set()
        done.set()
        sender.join()
        sys.setswitchinterval(switch)
        signal.signal(signal.SIGTERM, previous)
    assert info.value.signum == signal.SIGTERM
    assert load_checkpoint(out / "checkpoint.pt")["loop"]["step"] == info.value.step


@pytest.mark.parametrize("mode", ["update", "optimizer"])
def test_compiled_update_trains_like_the_eager_one(tmp_path, mode):
    cfg = make_config("dqn", **{**FAST, "total_steps": 500, "learning_starts": 100})
    (eager,) = Trainer("dqn", cfg, tmp_path / "e", progress=False).run()
    (compiled,) = Trainer("dqn", cfg, tmp_path / "c", progress=False, compile=mode).run()
    assert compiled["compile"] == mode and eager["episodes"] == compiled["episodes"]
    for a, b in zip(_rows(tmp_path / "e"), _rows(tmp_path / "c"), strict=True):
        assert a["return"] == b["return"]


def test_compiled_rmsprop_steps_train_psadpg_like_the_eager_ones(tmp_path):
    """PSADPG's two centered-RMSProp optimisers, compiled: the same run up to float rounding."""
    cfg = make_config(
        "psadpg", **{**FAST, "total_steps": 500, "learning_starts": 100, "optimizer": "rmsprop"}
    )
    Trainer("psadpg", cfg, tmp_path / "e", progress=False).run()
    Trainer("psadpg", cfg, tmp_path / "c", progress=False, compile="optimizer").run()
    eager, compiled = _rows(tmp_path / "e"), _rows(tmp_path / "c")
    assert [r["return"] for r in eager] == [r["return"] for r in compiled]
    for column in ("loss", "actor_loss"):
        a = np.array([float(r[column]) for r in eager if r[column]])
        b = np.array([float(r[column]) for r in compiled if r[column]])
        assert len(a) > 0 and np.allclose(a, b, rtol=1e-4, atol=1e-6), np.abs(a - b).max()


def test_seeds_trained_apart_keep_their_own_segments_when_resumed_together(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    first = [_train("dqn", [d], [seed], total_steps=400)[0] for d, seed in ((a, 0), (b, 1))]
    both = Trainer("dqn", None, [a, b], resume=True, total_steps=800, progress=False).run()
    for alone, together in zip(first, both, strict=True):
        mine, kept = alone["segments"][0], together["segments"][0]  # its own first invocation
        assert kept == {**mine, "wall_time_s": pytest.approx(mine["wall_time_s"], abs=0.05)}
        assert together["segments"][1]["seeds_in_batch"] == 2
    assert both[0]["segments"][0]["wall_time_s"] != both[1]["segments"][0]["wall_time_s"]
