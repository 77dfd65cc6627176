"""The pure parts of benchmarks/learning_minatar.py that its reported figures rest on."""

import argparse
import contextlib
import doctest
import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import load_benchmark

bench = load_benchmark("learning_minatar")
_PATH = Path(bench.__file__)


def test_running_mean_covers_the_last_window_of_episodes_ended_by_each_frame():
    steps = np.arange(1, 201) * 10  # an episode ends every 10 frames
    returns = np.arange(200, dtype=float)
    out = bench.running_mean_at(steps, returns, np.array([5, 10, 1000, 2000]))
    assert np.isnan(out[0])  # no episode has ended by frame 5
    assert out[1] == 0.0
    assert out[2] == pytest.approx(np.mean(returns[:100]))
    assert out[3] == pytest.approx(np.mean(returns[100:200]))


def test_max_drop_is_the_largest_fall_below_the_running_peak():
    assert bench.max_drop(np.array([0.0, 1, 3, 2, 4, 1, 5])) == 3.0
    assert bench.max_drop(np.array([np.nan, 1.0, 2.0])) == 0.0
    assert np.isnan(bench.max_drop(np.array([np.nan])))


def _row(final, drop, budget=100_000):
    return {"budget": budget, "final": final, "drop": drop, "spread": float(np.std(final))}


def test_claims_are_judged_on_the_numbers_and_name_the_budget():
    near = {
        ("Breakout", "psadpg"): _row([3.0, 3.05], [0.1, 0.1]),
        ("Breakout", "dqn"): _row([3.5, 3.6], [0.3, 0.3]),
    }
    stable, almost = bench.claims(near, 500_000)
    assert 'more stable than DQN"**: holds at this budget (100000 frames of 500000)' in stable
    assert 'almost achieves the result of DQN"** ' in almost and ": holds at this budget" in almost
    far = {
        ("Breakout", "psadpg"): _row([0.0, 2.0], [0.5, 0.6], budget=500_000),
        ("Breakout", "dqn"): _row([3.5, 3.6], [0.3, 0.3], budget=500_000),
    }
    stable, almost = bench.claims(far, 500_000)
    assert ": fails at the full budget" in stable and ": fails at the full budget" in almost
    assert "unclear" in bench.claims({}, 500_000)[0]


def test_claims_judge_the_icl_variant_by_name_and_the_report_gives_both():
    rows = {
        ("Freeway", "psadpg"): _row([0.0, 2.0], [0.5, 0.6], budget=500_000),
        ("Freeway", "psadpg-icl"): _row([18.0, 18.5], [0.1, 0.1], budget=500_000),
        ("Freeway", "dqn"): _row([21.0, 22.0], [0.3, 0.3], budget=500_000),
    }
    stable, almost = bench.claims(rows, 500_000, "psadpg-icl")
    assert '"**, judged for PSADPG + ICL: holds at the full budget' in stable
    assert "PSADPG + ICL vs DQN — Freeway: drop 0.10 vs 0.30" in stable
    assert ", judged for PSADPG + ICL (read as" in almost and "on 1 of 1 games" in almost
    assert "Freeway: 18.25 vs 21.50" in almost
    assert "No game has both PSADPG + ICL and DQN" in bench.claims({}, 500_000, "psadpg-icl")[0]
    for key in rows:
        rows[key] |= {"seeds": 2, "greedy": [], "sample": [], "eval_steps": [], "cut": {}}
    args = argparse.Namespace(eval_episodes=10, full_budget=500_000)
    text = bench.report(rows, args, {})
    assert text.count("more stable than DQN") == 2 and text.count("judged for PSADPG + ICL") == 2
    del rows[("Freeway", "psadpg-icl")]
    assert "judged for" not in bench.report(rows, args, {})


def test_record_timing_appends_one_entry_per_part(tmp_path):
    path = tmp_path / "timings.json"
    bench.record_timing(path, "dqn Breakout", 1.5)
    bench.record_timing(path, "psadpg Breakout", 2.5)
    assert json.loads(path.read_text()) == [{"dqn Breakout": 1.5}, {"psadpg Breakout": 2.5}]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["timings.json", "timings.json.lock"]


def _record_many(path, worker):
    for k in range(25):
        bench.record_timing(path, f"part {worker}.{k}", float(k))


def test_record_timing_from_parallel_parts_loses_no_entry(tmp_path):
    import multiprocessing

    path = tmp_path / "timings.json"
    ctx = multiprocessing.get_context("fork")
    workers = [ctx.Process(target=_record_many, args=(path, w)) for w in range(4)]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    keys = {k for entry in json.loads(path.read_text()) for k in entry}
    assert keys == {f"part {w}.{k}" for w in range(4) for k in range(25)}


def test_sb3_dqn_epsilon_follows_minatar_frames_whatever_the_learn_call():
    assert bench._epsilon_at(1.0, 500_000) == 1.0  # frame 0
    assert bench._epsilon_at(0.5, 100_000) == pytest.approx(0.55)  # frame 50000
    assert bench._epsilon_at(0.8, 500_000) == pytest.approx(0.1)  # frame 100000: anneal done
    assert bench._epsilon_at(0.0, 500_000) == pytest.approx(0.1)


def _args(tmp_path, *argv):
    import argparse

    ns = argparse.Namespace(games=list(bench.GAMES), learners=list(bench.LEARNERS), seeds=None)
    ns.out, ns.frames = tmp_path, 500_000
    for key, value in zip(argv[::2], argv[1::2], strict=True):
        setattr(ns, key, value)
    return ns


def test_the_plan_batches_our_seeds_and_runs_sb3_one_seed_per_process_on_its_games(tmp_path):
    parts = bench.plan(_args(tmp_path))
    assert bench.Part("psadpg", "Freeway", (0, 1, 2, 3, 4)) in parts
    assert bench.Part("psadpg-icl", "Seaquest", (0, 1, 2)) in parts
    sb3 = [p for p in parts if p.learner.startswith("sb3")]
    assert {p.game for p in sb3} == set(bench.SB3_GAMES) and len(sb3) == 2 * 2 * 3
    assert {p.seeds for p in sb3} == {(0,), (1,), (2,)}
    assert len(parts) == 5 * 3 + len(sb3)
    two = bench.plan(_args(tmp_path, "games", ["Asterix"], "learners", ["dqn", "sb3-td3"]))
    assert two == [bench.Part("dqn", "Asterix", (0, 1, 2, 3, 4))]  # SB3 anchors skip Asterix
    assert two[0].name() == "dqn Asterix 5 seeds"
    assert bench.Part("sb3-dqn", "Breakout", (2,)).name() == "sb3-dqn Breakout seed 2"


def test_the_estimate_counts_from_the_least_advanced_seed_scaled_by_the_seeds(tmp_path):
    args = _args(tmp_path)
    part = bench.Part("dqn", "Breakout", (0, 1))  # 2 of the default 5 seeds
    per_100k = bench.SECONDS_PER_100K["dqn"] * 2 / 5
    assert bench.remaining_seconds(part, args) == pytest.approx(5 * per_100k)
    for seed, steps in ((0, 300_000), (1, 200_000)):
        (run,) = bench.run_dirs(tmp_path, "dqn", "Breakout", [seed])
        run.mkdir(parents=True)
        (run / "summary.json").write_text(json.dumps({"total_steps": steps}))
    assert bench.remaining_seconds(part, args) == pytest.approx(3 * per_100k)
    (run / "metrics.csv").write_text("step,episode,return,length\n250000,9,1.0,40\n")
    assert bench.remaining_seconds(part, args) == pytest.approx(2.5 * per_100k)  # past its stage
    sb3 = bench.Part("sb3-td3", "Breakout", (0,))
    assert bench.remaining_seconds(sb3, args) == pytest.approx(
        5 * bench.SECONDS_PER_100K["sb3-td3"]
    )
    args.frames = 100_000
    assert bench.remaining_seconds(part, args) == 0.0


_SAVING_CHILD = """
import signal, sys, time
def save(*_):
    time.sleep(1.0)  # a checkpoint takes a while to write
    open(sys.argv[1], "w").write("saved")
    sys.exit(130)
signal.signal(signal.SIGINT, save)
open(sys.argv[2], "w").write("started")
time.sleep(60)
"""

_DRIVER = """
import importlib.util, signal, sys
spec = importlib.util.spec_from_file_location("bench", sys.argv[1])
bench = importlib.util.module_from_spec(spec)
sys.modules["bench"] = bench
spec.loader.exec_module(bench)
signal.signal(signal.SIGTERM, bench._interrupt)
try:
    bench.run_to_end([sys.executable, "-c", sys.argv[2], sys.argv[3], sys.argv[4]])
except KeyboardInterrupt:
    sys.exit(7)
"""


@pytest.mark.slow
def test_sigterm_to_the_benchmark_lets_the_training_child_save_before_it_ends(tmp_path):
    import subprocess
    import time

    saved, started = tmp_path / "saved", tmp_path / "started"
    argv = [sys.executable, "-c", _DRIVER, str(_PATH), _SAVING_CHILD, str(saved), str(started)]
    driver = subprocess.Popen(argv)
    deadline = time.monotonic() + 60
    while not started.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    driver.terminate()
    assert driver.wait(timeout=60) == 7  # the interrupt went on, after the child
    assert saved.read_text() == "saved"  # subprocess.run would have killed it after 0.25 s


_HEARS_SIGINT = """
import signal, time
signal.signal(signal.SIGINT, signal.default_int_handler)  # even if started with it ignored
print("ready", flush=True)
time.sleep(60)
"""

_DEAF_WITH_A_DEAF_CHILD = """
import signal, subprocess, sys, time
signal.signal(signal.SIGINT, signal.SIG_IGN)  # inherited by the grandchild
grandchild = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
print(grandchild.pid, flush=True)
time.sleep(60)
"""


def _started(script, **popen):
    """A Python child running ``script``, once it has printed its first line; that line."""
    import subprocess

    child = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, **popen)
    line = child.stdout.readline().decode().strip()
    child.stdout.close()
    return child, line


def _running(pid):
    """Whether ``pid`` is a live process (a zombie no reaper collected counts as ended)."""
    stat = Path(f"/proc/{pid}/stat")
    return stat.exists() and stat.read_text().rsplit(")", 1)[1].split()[0] != "Z"


def test_wait_out_lets_a_child_that_hears_sigint_end_by_it(capsys):
    import signal
    import time

    child, line = _started(_HEARS_SIGINT)
    assert line == "ready"
    start = time.monotonic()
    bench.wait_out([child], grace_s=30.0)
    assert time.monotonic() - start < 15  # it ended on SIGINT, not at the grace
    assert child.returncode == -signal.SIGINT
    assert "[killed]" not in capsys.readouterr().err


def test_wait_out_kills_hung_children_and_their_process_groups_within_one_grace(capsys):
    import signal
    import time

    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    hung = [_started(_DEAF_WITH_A_DEAF_CHILD, process_group=0) for _ in range(2)]
    grandchildren = [int(line) for _, line in hung]
    assert all(_running(pid) for pid in grandchildren)
    start = time.monotonic()
    bench.wait_out([child for child, _ in hung], grace_s=2.0)
    assert time.monotonic() - start < 10  # one grace for all, not one each
    assert [child.returncode for child, _ in hung] == [-signal.SIGKILL] * 2
    deadline = time.monotonic() + 10
    while any(map(_running, grandchildren)) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(map(_running, grandchildren))  # killed with their parent's group
    err = capsys.readouterr().err
    for child, _ in hung:
        assert f"[killed] pid {child.pid} had not exited 2 s after SIGINT" in err
    assert "its last checkpoint stands" in err
    assert {sig: signal.getsignal(sig) for sig in handlers} == handlers  # Ctrl-C heard again


@pytest.mark.slow
def test_jobs_runs_parts_in_parallel_child_processes_and_reports_them(tmp_path):
    import subprocess

    pytest.importorskip("minatar")
    out = tmp_path / "bench"
    argv = [sys.executable, str(_PATH), "--games", "Breakout", "--learners", "psadpg", "dqn"]
    argv += ["--seeds", "0", "--frames", "200", "--eval-episodes", "1", "--jobs", "2"]
    argv += ["--out", str(out), "--compile", "none"]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "[plan] 2 of 2 parts left to 200 frames" in done.stdout
    assert "[done] psadpg Breakout seed 0" in done.stdout
    assert "[done] dqn Breakout seed 0" in done.stdout
    logs = sorted(p.name for p in (out / "logs").iterdir())
    assert logs == ["dqn-Breakout-seeds0.log", "psadpg-Breakout-seeds0.log"]
    timings = json.loads((out / "timings.json").read_text())
    assert sorted(k for entry in timings for k in entry) == [
        "dqn Breakout seed 0 to 200 frames (+ eval)",
        "psadpg Breakout seed 0 to 200 frames (+ eval)",
    ]
    assert "- dqn Breakout seed 0 to 200 frames (+ eval):" in done.stdout  # in the report
    assert (out / "minatar.png").is_file() and (out / "results-minatar.json").is_file()
    args = _args(out, "frames", 200, "games", ["Breakout"], "learners", ["psadpg", "dqn"])
    args.seeds = [0]
    assert [bench.remaining_seconds(p, args) for p in bench.plan(args)] == [0.0, 0.0]
    again = subprocess.run(argv, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr[-3000:]
    assert len(json.loads((out / "timings.json").read_text())) == 2  # no timing for no work


def _descendants(pid):
    import subprocess

    found, todo = [], [pid]
    while todo:
        ps = subprocess.run(["pgrep", "-P", str(todo.pop())], capture_output=True, text=True)
        kids = [int(x) for x in ps.stdout.split()]
        found += kids
        todo += kids
    return found


@pytest.mark.slow
def test_sigterm_to_jobs_started_with_sigint_ignored_saves_every_run_and_leaves_no_process(
    tmp_path,
):
    """`cmd &` from a script starts Python with SIGINT ignored: the stop must still reach
    the parts, which save their checkpoints mid-run, and nothing keeps running."""
    import signal
    import subprocess
    import time

    pytest.importorskip("minatar")
    from agents.checkpoint import load_checkpoint

    out = tmp_path / "bench"
    argv = [sys.executable, str(_PATH), "--games", "Breakout", "--learners", "psadpg", "dqn"]
    argv += ["--seeds", "0", "--frames", "50000", "--checkpoint-every", "100000"]
    argv += ["--eval-episodes", "1", "--jobs", "2", "--out", str(out), "--compile", "none"]

    def ignore_sigint():
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    driver = subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=ignore_sigint
    )
    runs = [out / "psadpg" / "psadpg-MinAtar-Breakout-v1-seed0"]
    runs += [out / "dqn" / "dqn-MinAtar-Breakout-v1-seed0"]
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and not all((r / "metrics.csv").is_file() for r in runs):
        time.sleep(0.2)
    time.sleep(2.0)  # both are training now
    family = _descendants(driver.pid)
    assert len(family) >= 4  # two parts, each with its saei-train
    try:
        driver.terminate()
        stdout, stderr = driver.communicate(timeout=120)
        assert driver.returncode == 1
        assert "interrupted; every run saved its checkpoint, rerun the same command" in stderr
        assert "Traceback" not in stderr
        for run in runs:  # saved on the signal: no checkpoint was due before 100000 steps
            step = load_checkpoint(run / "checkpoint.pt")["loop"]["step"]
            assert 0 < step < 50_000
        time.sleep(0.5)
        alive = [pid for pid in family if Path(f"/proc/{pid}").exists()]
        assert not alive, (alive, stdout)
    except BaseException:  # a failure leaves nothing training
        for pid in [driver.pid, *family]:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        raise


def test_the_plan_line_counts_only_the_parts_left_and_bounds_the_wall_time():
    line = bench.plan_line([0.0, 7200.0, 1800.0, 0.0], 500_000, 2)
    assert line.startswith("[plan] 2 of 4 parts left to 500000 frames: about 2.5 h of one core")
    assert line.endswith("at least 2.0 h with --jobs 2")  # the longest part bounds it
    assert bench.plan_line([0.0], 100, 1).startswith("[plan] 0 of 1 parts left")


def test_the_benchmark_docstring_examples_hold():
    pytest.importorskip("stable_baselines3")  # sb3_class's
    flags = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
    assert doctest.testmod(bench, optionflags=flags) == (0, 4)  # plan_line, eval_note, sb3_class


def test_a_table_row_says_which_evaluations_it_holds():
    rows = {("Breakout", "sb3-td3"): _row([0.2, 0.3, 0.1], [0.5, 0.6, 0.4], budget=100_000)}
    rows[("Breakout", "sb3-td3")] |= {"seeds": 3, "greedy": [0.0, 0.6], "sample": [0.3, 0.4]}
    rows[("Breakout", "sb3-td3")] |= {"eval_steps": [100_000], "cut": {}}
    args = argparse.Namespace(eval_episodes=10, full_budget=500_000)
    (row,) = [line for line in bench.report(rows, args, {}).splitlines() if "SB3 TD3" in line]
    assert "| 0.30 ± 0.30 | 0.35 ± 0.05 | 0.08 | 0.50 ± 0.08 |" in row  # greedy, sampled: 2 seeds
    assert row.endswith(" <!-- 2 of 3 seeds evaluated, the others mid-stage -->")


def test_jobs_below_one_is_refused(tmp_path):
    import subprocess

    argv = [sys.executable, str(_PATH), "--jobs", "0", "--out", str(tmp_path)]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "--jobs must be at least 1, got 0" in done.stderr


def _sb3_dqn_breakout_argv(out: Path, frames: int, checkpoint_every: int) -> list[str]:
    """The benchmark on SB3 DQN, Breakout, seed 0, one evaluation episode, no report."""
    argv = [sys.executable, str(_PATH), "--games", "Breakout", "--learners", "sb3-dqn"]
    argv += ["--seeds", "0", "--frames", str(frames), "--checkpoint-every", str(checkpoint_every)]
    return [*argv, "--eval-episodes", "1", "--out", str(out), "--no-report"]


def _transitions(replay: Path) -> int:
    """How many transitions an SB3 replay-buffer pickle holds."""
    from stable_baselines3.common.save_util import load_from_pkl

    return int(load_from_pkl(replay).size())


def _episodes(run: Path) -> list[int]:
    return [int(line.split(",")[1]) for line in (run / "metrics.csv").read_text().split()[1:]]


@pytest.mark.slow
def test_an_sb3_run_resumes_from_its_last_commit_whatever_a_crash_left_and_refuses_a_second_holder(
    tmp_path,
):
    import fcntl
    import subprocess

    pytest.importorskip("minatar")
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "bench"

    def bench_run(frames):
        argv = _sb3_dqn_breakout_argv(out, frames, checkpoint_every=100)
        return subprocess.run(argv, capture_output=True, text=True, timeout=300)

    def files(run):
        return sorted(p.name for p in run.iterdir() if p.suffix in (".zip", ".pkl", ".json"))

    assert bench_run(300).returncode == 0
    (run,) = bench.run_dirs(out, "sb3-dqn", "Breakout", [0])
    state = json.loads((run / "state.json").read_text())
    assert state["step"] == 300 and state["model"] == "model-300.zip"
    assert _transitions(run / "replay-300.pkl") == 300  # the checkpoint holds every step
    committed = ["bench_eval.json", "model-300.zip", "replay-300.pkl", "state.json", "summary.json"]
    assert files(run) == committed  # the commits at 100 and 200 are gone
    with open(run / ".sb3.lock", "w") as held:
        fcntl.flock(held, fcntl.LOCK_EX)
        busy = bench_run(400)
    assert busy.returncode == 1 and "is in use by another run of this benchmark" in busy.stderr
    # A SIGKILL during the save at step 350: its model in place, its replay half
    # written, state.json still naming step 300, a row logged after it. The
    # commit's episode count is raised by 1000 to see the resume continue it.
    (run / "model-350.zip").write_bytes(b"half a model")
    (run / "replay-350.pkl.tmp").write_bytes(b"half a replay")
    with open(run / "metrics.csv", "a") as fh:
        fh.write("340,999,1.0,40\n")
    (run / "summary.json").unlink()
    (run / "state.json").write_text(json.dumps({**state, "episode": state["episode"] + 1000}))
    before = _episodes(run)[:-1]
    resumed = bench_run(400)
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads((run / "summary.json").read_text())["total_steps"] == 400
    assert files(run) == [name.replace("300", "400") for name in committed]
    assert _transitions(run / "replay-400.pkl") == 400
    after = _episodes(run)
    assert after[: len(before)] == before and 999 not in after  # the row past the commit is gone
    assert after[len(before) :] == list(range(before[-1] + 1001, after[-1] + 1))


@pytest.mark.slow
def test_sigterm_stops_an_sb3_run_saved_between_two_steps(tmp_path):
    import subprocess
    import time

    pytest.importorskip("minatar")
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "bench"
    proc = subprocess.Popen(
        _sb3_dqn_breakout_argv(out, 1_000_000, checkpoint_every=1_000_000),
        stderr=subprocess.PIPE,
        text=True,
    )
    (run,) = bench.run_dirs(out, "sb3-dqn", "Breakout", [0])
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(bench.read_curve(run)[0]) < 3:
        time.sleep(0.1)
    assert len(bench.read_curve(run)[0]) >= 3, "no three episodes logged in 120 s"
    proc.terminate()
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1 and "interrupted; every run saved its checkpoint" in err
    state = json.loads((run / "state.json").read_text())
    assert 0 < state["step"] < 1_000_000 and (run / state["model"]).is_file()
    assert _transitions(run / state["replay"]) == state["step"]  # saved between two steps
    assert not (run / "summary.json").exists()  # stopped, not finished
    argv = _sb3_dqn_breakout_argv(out, state["step"] + 50, checkpoint_every=1_000_000)
    resumed = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads((run / "summary.json").read_text())["total_steps"] == state["step"] + 50


@pytest.fixture
def one_torch_thread():
    """One torch thread, as the benchmark's main() sets: more crawl on a busy machine."""
    torch = pytest.importorskip("torch")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.mark.slow
@pytest.mark.parametrize("learner", ["sb3-td3", "sb3-sac"])
def test_the_surrogate_sb3_learners_train_resume_and_evaluate_through_the_wrapper(
    tmp_path, monkeypatch, one_torch_thread, learner
):
    """In-process, learning from step 100 (MinAtar's 5000 is out of reach here): one update
    per step after it, none lost or repeated by the resume, a learned entropy coefficient."""
    import argparse

    pytest.importorskip("minatar")
    pytest.importorskip("stable_baselines3")
    make = bench.sb3_model

    def learning_early(*a):
        model = make(*a)
        model.learning_starts = 100  # saved with the model, so the resume keeps it
        return model

    monkeypatch.setattr(bench, "sb3_model", learning_early)
    args = argparse.Namespace(out=tmp_path, checkpoint_every=100)
    for frames in (200, 300):  # the second call resumes the first's checkpoint
        args.frames = frames
        assert bench.train_sb3(learner, "Breakout", 0, args) > 0
    (run,) = bench.run_dirs(tmp_path, learner, "Breakout", [0])
    assert json.loads((run / "summary.json").read_text())["total_steps"] == 300
    assert _transitions(run / "replay-300.pkl") == 300
    model = bench.sb3_class(learner).load(run / "model-300.zip")
    assert model.num_timesteps == 300
    assert model._n_updates == 200  # steps 101 to 300, one update each
    if learner == "sb3-sac":
        assert float(model.log_ent_coef.detach()) < 0.0  # alpha learned down from 1
    evaluation = bench.evaluate_run(learner, "Breakout", run, episodes=2)
    assert evaluation["step"] == 300 and evaluation["episodes"] == 2
    assert json.loads((run / "bench_eval.json").read_text()) == evaluation
    assert {"greedy", "sample"} <= set(evaluation)


def test_probes_run_only_when_named(tmp_path):
    import subprocess

    def plan_line(*learners):
        argv = [sys.executable, str(_PATH), "--report-only", "--games", "Breakout"]
        argv += ["--out", str(tmp_path), *(["--learners", *learners] if learners else [])]
        done = subprocess.run(argv, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr[-3000:]
        return next(line for line in done.stdout.splitlines() if line.startswith("[plan]"))

    assert "sb3-sac" in bench.PROBES and "sb3-sac" not in bench.LEARNERS
    assert plan_line().startswith("[plan] 9 of 9 parts")  # 3 batched parts + 2 x 3 SB3 seeds
    assert plan_line("sb3-sac").startswith("[plan] 3 of 3 parts")  # one per seed
