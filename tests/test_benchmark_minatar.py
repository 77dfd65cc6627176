"""The MinAtar benchmark: its plan, its runner, the SB3 parts' resume and the report's claims."""

import doctest
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from benchmarks import learning_minatar as bench
from benchmarks import minatar_report as report
from benchmarks import runner


def _args(tmp_path, *argv):
    return bench.parse_args(["--out", str(tmp_path), *argv])


def _run(path, steps, returns, total_steps=None, evals=None):
    """A run directory: an episode ending at each of ``steps`` with ``returns``, a summary
    at ``total_steps`` (default: the last step) and ``evals`` (mode -> its JSON) beside."""
    path.mkdir(parents=True, exist_ok=True)
    rows = [f"{s},{k + 1},{r},10" for k, (s, r) in enumerate(zip(steps, returns, strict=True))]
    (path / "metrics.csv").write_text("\n".join(["step,episode,return,length", *rows]) + "\n")
    total = int(steps[-1]) if total_steps is None else total_steps
    (path / "summary.json").write_text(json.dumps({"total_steps": total}))
    for mode, result in (evals or {}).items():
        (path / f"eval_{mode}.json").write_text(json.dumps(result))
    return path


def _eval(trained_steps, mean, cut=0, episodes=10, max_steps=bench.EVAL_MAX_STEPS):
    return {"trained_steps": trained_steps, "episodes": episodes, "max_steps": max_steps,
            "mean_return": mean, "cut_episodes": cut}  # fmt: skip


def test_the_plan_batches_our_seeds_and_runs_sb3_one_seed_per_process_on_its_games(tmp_path):
    parts = bench.plan(_args(tmp_path))
    assert bench.Part("psadpg", "Freeway", (0, 1, 2, 3, 4)) in parts
    assert bench.Part("psadpg-icl", "Seaquest", (0, 1, 2)) in parts
    sb3 = [p for p in parts if p.learner.startswith("sb3")]
    assert {p.game for p in sb3} == set(bench.SB3_GAMES) and len(sb3) == 2 * 2 * 3
    assert {p.seeds for p in sb3} == {(0,), (1,), (2,)}  # the probe sb3-sac is not in
    assert len(parts) == 5 * 3 + len(sb3)
    two = bench.plan(_args(tmp_path, "--games", "Asterix", "--learners", "dqn", "sb3-td3"))
    assert two == [bench.Part("dqn", "Asterix", (0, 1, 2, 3, 4))]  # SB3 anchors skip Asterix
    assert two[0].name() == "dqn Asterix 5 seeds"
    probe = bench.plan(_args(tmp_path, "--games", "Breakout", "--learners", "sb3-sac"))
    assert [p.name() for p in probe] == [f"sb3-sac Breakout seed {s}" for s in range(3)]


def test_the_estimate_counts_from_the_least_advanced_seed_scaled_by_the_seeds(tmp_path):
    args = _args(tmp_path)
    part = bench.Part("dqn", "Breakout", (0, 1))  # 2 of the default 5 seeds
    per_100k = bench.LEARNERS["dqn"].seconds_per_100k * 2 / 5
    assert bench.remaining_seconds(part, args) == pytest.approx(5 * per_100k)
    runs = part.runs(tmp_path)
    _run(runs[0], [300_000], [1.0])
    _run(runs[1], [150_000, 250_000], [1.0, 1.0], total_steps=200_000)  # past its last stage
    assert bench.remaining_seconds(part, args) == pytest.approx(2.5 * per_100k)
    sb3 = bench.Part("sb3-td3", "Breakout", (0,))
    assert bench.remaining_seconds(sb3, args) == pytest.approx(
        5 * bench.LEARNERS["sb3-td3"].seconds_per_100k
    )
    assert bench.remaining_seconds(part, _args(tmp_path, "--frames", "100000")) == 0.0


def test_the_screening_winner_is_confirmed_on_every_game_with_its_extra_seeds_apart(tmp_path):
    args = _args(tmp_path, "--learners", "psadpg-exp-ent0.6", "--seeds", "3", "4")
    parts = bench.plan(args)
    assert [p.game for p in parts] == list(bench.GAMES)
    assert {p.seeds for p in parts} == {(3, 4)}  # beside the runs of seeds 0 to 2
    screened = bench.plan(_args(tmp_path, "--learners", "psadpg-exp-twin"))
    assert [p.game for p in screened] == list(bench.SCREEN_GAMES)


def test_a_report_of_learners_without_runs_is_refused_before_the_figure(tmp_path, capsys):
    """A committed figure is not drawn over with empty panels: the report names what is missing."""
    _run(bench.Part("dqn", "Breakout", (0,)).runs(tmp_path)[0], [500_000], [1.0])
    figure = tmp_path / "f.png"
    argv = ["--report-only", "--out", str(tmp_path), "--figure", str(figure), "--seeds", "0"]
    with pytest.raises(SystemExit) as refused:
        bench.main([*argv, "--learners", "dqn", "sb3-dqn", "--games", "Breakout", "Asterix"])
    assert refused.value.code == 2 and not figure.exists()
    err = capsys.readouterr().err.strip()
    assert err == (
        f"learning_minatar: no runs of sb3-dqn on Breakout, dqn on Asterix in {tmp_path}: "
        "train them first (the same command without --report-only) or leave them out"
    )
    bench.main([*argv, "--learners", "dqn", "--games", "Breakout"])
    assert figure.is_file()


def test_the_plan_line_counts_the_parts_left_and_bounds_the_wall_time():
    line = bench.plan_line([7200.0, 1800.0], 4, 500_000, 2)
    assert line.startswith("[plan] 2 of 4 parts left to 500000 frames: about 2.5 h of one core")
    assert line.endswith("at least 2.0 h with --jobs 2")  # the longest part bounds it
    assert bench.plan_line([], 1, 100, 1).startswith("[plan] 0 of 1 parts left")


def test_a_part_resumes_its_runs_and_is_done_once_trained_and_evaluated_there(tmp_path):
    args = _args(tmp_path, "--frames", "1000", "--eval-episodes", "10", "--compile", "none")
    part = bench.Part("psadpg-icl", "Freeway", (0, 1))
    first = next(bench.commands(part, args))  # the evaluations come once it has trained
    assert first[first.index("--total-steps") + 1] == "1000" and "--checkpoint-every" in first
    assert first[-4:] == ["--store", "interpolated", "--compile", "none"]  # a fresh start
    runs = part.runs(tmp_path)
    _run(runs[0], [10], [0.0])  # killed before its first checkpoint
    assert next(bench.commands(part, args))[-1] == "--overwrite"
    for run in runs:
        _run(run, [500], [1.0]).joinpath("checkpoint.pt").write_bytes(b"")
    resume = next(bench.commands(part, args))
    assert "--resume" in resume and "interpolated" not in resume  # the runs keep their config
    for run in runs:
        _run(run, [1000], [1.0], evals={"greedy": _eval(1000, 1.0), "sample": _eval(1000, 1.0)})
    assert list(bench.commands(part, args)) == []  # done
    _run(runs[1], [1000], [1.0], evals={"greedy": _eval(1000, 1.0, episodes=3)})
    (again,) = bench.commands(part, args)  # only what is missing: run 1's greedy evaluation
    assert again[3:6] == [str(runs[1]), "--mode", "greedy"]


def test_a_learner_variant_is_one_table_entry(tmp_path, monkeypatch):
    expected = bench.Learner("PSADPG expected", "ours", "psadpg", ("--critic", "expected"), 2, 900)
    simplex = bench.Learner(
        "SB3 TD3 simplex", "sb3", "TD3", ("--policy", "m:C"), 1, 900, ("Breakout",)
    )
    monkeypatch.setitem(bench.LEARNERS, "psadpg-expected", expected)
    monkeypatch.setitem(bench.LEARNERS, "sb3-td3-simplex", simplex)
    args = _args(
        tmp_path, "--learners", "psadpg-expected", "sb3-td3-simplex", "--games", "Breakout"
    )
    ours, sb3 = bench.plan(args)
    assert (ours.name(), sb3.name()) == (
        "psadpg-expected Breakout 2 seeds",
        "sb3-td3-simplex Breakout seed 0",
    )
    train = next(bench.commands(ours, args))
    assert train[3:4] == ["psadpg"] and train[train.index("--critic") + 1] == "expected"
    assert train[train.index("--out") + 1] == str(tmp_path / "psadpg-expected")
    (script,) = bench.commands(sb3, args)
    assert script[2:3] == ["TD3"] and script[-2:] == ["--policy", "m:C"]
    assert script[script.index("--out") + 1] == str(
        tmp_path / "sb3-td3-simplex" / "sb3-td3-simplex-MinAtar-Breakout-v1-seed0"
    )
    assert len(bench.plan(_args(tmp_path, "--learners", "psadpg-expected"))) == 5  # all games


def test_jobs_below_one_is_refused(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        _args(tmp_path, "--jobs", "0")
    assert (
        stop.value.code == 2
        and "argument --jobs: must be at least 1, got 0" in capsys.readouterr().err
    )
    assert not tmp_path.joinpath("minatar.png").exists()


def test_run_parts_stops_a_part_at_its_first_failing_command_and_runs_the_others(tmp_path):
    def touch(name):
        return [sys.executable, "-c", f"open({str(tmp_path / name)!r}, 'w')"]

    fail = [sys.executable, "-c", "raise SystemExit(3)"]
    parts = {"a": [touch("a1"), fail, touch("a2")], "b": [touch("b1"), touch("b2")]}
    seconds, failed = runner.run_parts(parts, jobs=2, logs=tmp_path / "logs")
    assert failed == ["a"] and list(seconds) == ["b"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a1", "b1", "b2", "logs"]
    assert sorted(p.name for p in (tmp_path / "logs").iterdir()) == ["a.log", "b.log"]


def test_run_parts_tells_an_interrupted_part_from_a_failed_one(capsys):
    killed = [sys.executable, "-c", "import os, signal; os.kill(os.getpid(), signal.SIGTERM)"]
    saved = [sys.executable, "-c", "raise SystemExit(130)"]  # saved its checkpoint, as saei-train
    broken = [sys.executable, "-c", "raise SystemExit(3)"]
    seconds, failed = runner.run_parts({"k": [killed], "s": [saved], "b": [broken]})
    assert seconds == {} and failed == ["k", "s", "b"]
    out = capsys.readouterr().out
    assert "[interrupted (SIGTERM)] k" in out and "[interrupted (SIGINT)] s" in out
    assert "[failed (exit 3)] b" in out and "[failed]" not in out


def row(final, drop, budget=100_000):
    return {"budget": budget, "final": final, "drop": drop, "spread": float(np.std(final))}


def test_claims_are_judged_on_the_numbers_and_name_the_budget():
    near = {
        ("Breakout", "psadpg"): row([3.0, 3.05], [0.1, 0.1]),
        ("Breakout", "dqn"): row([3.5, 3.6], [0.3, 0.3]),
    }
    stable, almost = report.claims(near, 500_000, "psadpg", "PSADPG")
    assert 'more stable than DQN"**: holds at this budget (100000 frames of 500000)' in stable
    assert 'almost achieves the result of DQN"** ' in almost and ": holds at this budget" in almost
    far = {
        ("Breakout", "psadpg"): row([0.0, 2.0], [0.5, 0.6], budget=500_000),
        ("Breakout", "dqn"): row([3.5, 3.6], [0.3, 0.3], budget=500_000),
    }
    stable, almost = report.claims(far, 500_000, "psadpg", "PSADPG")
    assert ": fails at the full budget" in stable and ": fails at the full budget" in almost
    icl = {
        ("Freeway", "psadpg-icl"): row([18.0, 18.5], [0.1, 0.1], budget=500_000),
        ("Freeway", "dqn"): row([21.0, 22.0], [0.3, 0.3], budget=500_000),
    }
    stable, almost = report.claims(icl, 500_000, "psadpg-icl", "PSADPG + ICL")
    assert '"**, judged for PSADPG + ICL: holds at the full budget' in stable
    assert "PSADPG + ICL vs DQN — Freeway: drop 0.10 vs 0.30" in stable
    assert "on 1 of 1 games" in almost and "Freeway: 18.25 vs 21.50" in almost
    (none,) = report.claims({}, 500_000, "psadpg", "PSADPG")
    assert none == "No game has both PSADPG and DQN runs yet: both claims unclear."


def test_the_report_reads_the_runs_at_their_equal_budget_and_judges_the_claims(tmp_path):
    steps = np.arange(1, 301) * 10  # an episode every 10 frames, to 3000
    psadpg = [
        _run(tmp_path / "p0", steps, [3.0] * 300, evals={"greedy": _eval(3000, 2.0),
                                                         "sample": _eval(3000, 1.0)}),
        _run(tmp_path / "p1", steps, [3.1] * 300, evals={"greedy": _eval(2000, 9.0)}),  # older
    ]  # fmt: skip

    def both(at):
        return {"greedy": _eval(at, 4.0, cut=2), "sample": _eval(at, 3.0)}

    longer = np.arange(1, 401) * 10  # past the other learner's budget: cut at 3000
    dqn = [
        _run(tmp_path / "d0", longer, [4.0] * 150 + [3.5] * 250, evals=both(4000)),
        _run(tmp_path / "d1", steps, [4.0] * 150 + [3.7] * 150, evals=both(3000)),
    ]
    figure, results = tmp_path / "fig" / "minatar.png", tmp_path / "results.json"
    labels = {"psadpg": "PSADPG (one-hot)", "dqn": "DQN"}
    runs = {"Breakout": {"psadpg": psadpg, "dqn": dqn}, "Freeway": {}}
    text = report.write(runs, labels, ["psadpg"], 500_000, figure, results, {"dqn x": 12.0})
    lines = text.splitlines()
    assert lines[2] == (
        "| Breakout | PSADPG (one-hot) | 2 | 3000 | 3.05 ± 0.05 | 2.00 | 1.00 | 0.05 | 0.05 "
        "| 0.00 ± 0.00 |"
    )
    assert lines[3] == (
        "| Breakout | DQN | 2 | 3000 | 3.60 ± 0.10 | 4.00 ± 0.00 | 3.00 ± 0.00 | 0.10 | 0.10 "
        "| 0.40 ± 0.10 |"
    )
    assert (
        "Evaluations not of every seed at the row's budget: Breakout PSADPG (one-hot): 1 of 2 "
        "seeds evaluated, the others mid-stage; Breakout DQN: evaluated at 3000,4000." in lines
    )
    assert "cut at their step cap (the policy stalled): Breakout DQN greedy 4 of 20." in text
    assert '"**: holds at this budget (3000 frames of 500000)' in text  # more stable
    assert "it is on 1 of 1 games" in text and "Breakout: 3.05 vs 3.60 (± 0.10)" in text
    assert "- dqn x: 12 s" in text and figure.is_file()
    numbers = json.loads(results.read_text())
    assert set(numbers) == {"Breakout/psadpg", "Breakout/dqn"}
    assert numbers["Breakout/dqn"]["final"] == pytest.approx([3.5, 3.7])


def test_the_late_spread_averages_the_last_fifth_so_a_final_spike_counts_less(tmp_path):
    steps = np.arange(1, 301) * 10  # an episode every 10 frames, to 3000
    flat = _run(tmp_path / "flat", steps, [3.0] * 300)
    spike = _run(tmp_path / "spike", steps, [3.0] * 290 + [13.0] * 10)  # from frame 2910
    _, rows = report.summarise({"psadpg": [flat, spike]})
    # final windows 3.0 and 4.0; the last fifth's 10 points: 3.0 x 8, 3.4 and 4.0 (mean 3.14)
    assert rows["psadpg"]["spread"] == pytest.approx(0.5)
    assert rows["psadpg"]["late"] == pytest.approx([3.0, 3.14])
    assert rows["psadpg"]["late_spread"] == pytest.approx(0.07)
    header, _, line = report.table({("Breakout", "psadpg"): rows["psadpg"]}, {"psadpg": "P"})[:3]
    assert "| spread over seeds | late spread | largest drop after peak |" in header
    assert "| 0.50 | 0.07 | 0.00 ± 0.00 |" in line


def test_the_benchmark_docstring_examples_hold():
    sb3 = pytest.importorskip("benchmarks.minatar_sb3")
    for module in (bench, report, runner, sb3):
        assert doctest.testmod(module, optionflags=doctest.ELLIPSIS).failed == 0


@pytest.mark.slow
def test_the_benchmark_resumes_its_parts_and_skips_finished_ones(tmp_path, capsys):
    """Our DQN and SB3's on Breakout, 200 frames, extended to 300, then asked again."""
    pytest.importorskip("minatar")
    pytest.importorskip("stable_baselines3")
    argv = ["--games", "Breakout", "--learners", "dqn", "sb3-dqn", "--seeds", "0"]
    argv += ["--eval-episodes", "1", "--jobs", "2", "--compile", "none", "--out", str(tmp_path)]
    bench.main([*argv, "--frames", "200", "--checkpoint-every", "100"])
    out = capsys.readouterr().out
    assert "[plan] 2 of 2 parts left to 200 frames" in out
    assert "[done] dqn Breakout seed 0" in out and "[done] sb3-dqn Breakout seed 0" in out
    ours, sb3 = (bench.Part(lrn, "Breakout", (0,)).runs(tmp_path)[0] for lrn in ("dqn", "sb3-dqn"))
    first = {run: (run / "metrics.csv").read_text() for run in (ours, sb3)}
    bench.main([*argv, "--frames", "300", "--no-report"])
    out = capsys.readouterr().out
    assert "[plan] 2 of 2 parts left to 300 frames" in out
    assert "dqn --env MinAtar/Breakout-v1 --seeds 0" in out and "--resume" in out
    for run in (ours, sb3):
        assert runner.trained_steps(run) == 300
        assert (run / "metrics.csv").read_text().startswith(first[run])  # resumed, not restarted
        assert json.loads((run / "eval_greedy.json").read_text())["trained_steps"] == 300
    assert sorted(p.name for p in sb3.glob("rl_model*")) == [
        "rl_model_300_steps.zip",
        "rl_model_replay_buffer_300_steps.pkl",
    ]
    for _ in range(2):  # the second time without the checkpoints, as in a fresh clone
        bench.main([*argv, "--frames", "300"])
        out = capsys.readouterr().out
        assert "[plan] 0 of 2 parts left to 300 frames" in out and "$ python" not in out
        assert "| Breakout | SB3 DQN | 1 | 300 |" in out and "| Breakout | DQN | 1 | 300 |" in out
        for path in [*ours.glob("checkpoint.pt"), *sb3.glob("rl_model*")]:
            path.unlink()


def test_git_keeps_what_the_report_reads_of_the_benchmark_runs_and_not_their_checkpoints():
    root = Path(__file__).resolve().parents[1]
    if not (root / ".git").exists():
        pytest.skip("not a git checkout")
    run = "runs/minatar/sb3-td3/sb3-td3-MinAtar-Breakout-v1-seed0/"
    kept = [
        run + name
        for name in ("metrics.csv", "summary.json", "eval_greedy.json", "eval_sample.json")
    ]
    dropped = [run + name for name in ("checkpoint.pt", ".saei.lock", "learning_curve.png")]
    dropped += [run + "rl_model_10_steps.zip", run + "rl_model_replay_buffer_10_steps.pkl"]
    dropped += ["runs/minatar/logs/dqn Breakout.log", "runs/acrobot/metrics.csv"]
    argv = ["git", "check-ignore", "--no-index", "--stdin"]
    paths = "\n".join(kept + dropped)
    check = subprocess.run(argv, cwd=root, input=paths, capture_output=True, text=True)
    assert check.stdout.splitlines() == dropped


@pytest.mark.slow
def test_an_sb3_surrogate_run_resumes_through_its_checkpoint_with_its_replay(tmp_path, capsys):
    """TD3 through the wrapper, learning from step 100: one update per step after it, none lost
    or repeated by the resume; a newer checkpoint that does not load is passed over."""
    pytest.importorskip("minatar")
    sb3 = pytest.importorskip("benchmarks.minatar_sb3")
    from stable_baselines3 import TD3
    from stable_baselines3.common.save_util import load_from_pkl

    argv = ["TD3", "--env", "MinAtar/Breakout-v1", "--out", str(tmp_path), "--eval-episodes", "2"]
    argv += ["--checkpoint-every", "100", "--kwargs", '{"learning_starts": 100}']
    sb3.main([*argv, "--total-steps", "200"])
    rows = (tmp_path / "metrics.csv").read_text()
    (tmp_path / "rl_model_250_steps.zip").write_bytes(b"cut short")  # killed while saving
    (tmp_path / "rl_model_replay_buffer_250_steps.pkl").write_bytes(b"")
    sb3.main([*argv, "--total-steps", "300"])
    assert "rl_model_250_steps.zip: cannot load" in capsys.readouterr().err
    model = TD3.load(tmp_path / "rl_model_300_steps.zip")
    assert model.num_timesteps == 300 and model._n_updates == 200  # steps 101 to 300
    assert load_from_pkl(tmp_path / "rl_model_replay_buffer_300_steps.pkl").size() == 300
    assert (tmp_path / "metrics.csv").read_text().startswith(rows)
    header, *episodes = (tmp_path / "metrics.csv").read_text().splitlines()
    assert header == "step,episode,return,length,sampling_entropy,sampling_near_greedy_frac"
    for row in episodes:  # Breakout's 3 actions: entropy in [0, log 3]
        h, greedy = map(float, row.split(",")[4:])
        assert 0 <= h <= np.log(3) + 1e-9 and 0 <= greedy <= 1
    assert sorted(p.name for p in tmp_path.glob("rl_model*")) == [
        "rl_model_300_steps.zip",
        "rl_model_replay_buffer_300_steps.pkl",
    ]
    for mode in ("greedy", "sample"):
        result = json.loads((tmp_path / f"eval_{mode}.json").read_text())
        assert (result["trained_steps"], result["episodes"], len(result["returns"])) == (300, 2, 2)


def test_an_sb3_td3_run_learns_its_entropy_coefficient_and_resumes_with_it(tmp_path):
    pytest.importorskip("minatar")
    sb3 = pytest.importorskip("benchmarks.minatar_sb3")
    from stable_baselines3 import TD3

    flags = bench.LEARNERS["sb3-td3-simplex-auto0.6"].flags
    argv = ["TD3", "--env", "MinAtar/Breakout-v1", "--out", str(tmp_path), "--eval-episodes", "1"]
    argv += ["--checkpoint-every", "100", *flags[:-1]]
    kwargs = json.loads(flags[-1]) | {"learning_starts": 100}
    sb3.main([*argv, json.dumps(kwargs), "--total-steps", "150"])
    first = TD3.load(tmp_path / "rl_model_150_steps.zip", device="cpu").critic
    assert first.learned and first.target_entropy == pytest.approx(0.6 * np.log(3))
    assert first.coefficient() < 0.15  # the fresh actor's entropy is above 0.6 log 3
    sb3.main([*argv, json.dumps(kwargs), "--total-steps", "200"])
    second = TD3.load(tmp_path / "rl_model_200_steps.zip", device="cpu").critic
    assert second.coefficient() < first.coefficient()  # resumed from 150's, not from 0.15


@pytest.mark.slow
def test_an_sb3_run_stopped_by_sigterm_saves_its_step_and_resumes_from_it(tmp_path, capsys):
    """SIGTERM at step 150 (as ``kill`` sends it to a background job, where SIGINT is ignored):
    a checkpoint at 150, no summary, exit 143; the same command then ends at 200. SB3 leaves
    ``learn()`` before it stores and learns from the step whose callback said stop (the same
    point its CheckpointCallback saves at), so step 150 alone is neither kept nor learned."""
    pytest.importorskip("minatar")
    sb3 = pytest.importorskip("benchmarks.minatar_sb3")
    import signal

    from stable_baselines3 import TD3
    from stable_baselines3.common.save_util import load_from_pkl

    argv = ["TD3", "--env", "MinAtar/Breakout-v1", "--out", str(tmp_path), "--eval-episodes", "1"]
    argv += ["--checkpoint-every", "1000", "--kwargs", '{"learning_starts": 100}']
    argv += ["--total-steps", "200"]
    log_step = sb3.EpisodeLog._on_step

    def signalled_at_150(log):
        if log.num_timesteps == 150:
            signal.raise_signal(signal.SIGTERM)
        return log_step(log)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(sb3.EpisodeLog, "_on_step", signalled_at_150)
        with pytest.raises(SystemExit) as stopped:
            sb3.main(argv)
    assert stopped.value.code == 128 + signal.SIGTERM
    err = capsys.readouterr().err
    assert "minatar_sb3: interrupted by signal 15 at step 150; checkpoint saved to" in err
    assert sorted(p.name for p in tmp_path.glob("rl_model*")) == [
        "rl_model_150_steps.zip",
        "rl_model_replay_buffer_150_steps.pkl",
    ]
    assert not (tmp_path / "summary.json").exists()
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL  # the handlers are put back
    sb3.main(argv)
    model = TD3.load(tmp_path / "rl_model_200_steps.zip")
    assert model.num_timesteps == 200 and model._n_updates == 99  # steps 101 to 200 but 150
    assert load_from_pkl(tmp_path / "rl_model_replay_buffer_200_steps.pkl").size() == 199
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["total_steps"] == 200
    assert summary["config"] == {"policy": "MlpPolicy", "learning_starts": 100}


def test_the_sb3_episode_log_reports_the_entropy_the_env_sampled_from(tmp_path):
    sb3 = pytest.importorskip("benchmarks.minatar_sb3")
    path = tmp_path / "metrics.csv"
    sb3.keep_rows_to(path, 0, sb3.COLUMNS + sb3.DIAGNOSTICS)
    log = sb3.EpisodeLog(path, episodes=0)
    end = {"episode": {"r": 1.0, "l": 2}}
    for info in [{"action_probs": [0.5, 0.5]}, {"action_probs": [1.0, 0.0]} | end]:
        log.locals = {"infos": [info]}
        log._on_step()
    row = path.read_text().splitlines()[1].split(",")
    assert float(row[4]) == pytest.approx(np.log(2) / 2) and float(row[5]) == 0.5


def test_an_sb3_run_logged_before_the_diagnostics_keeps_its_four_columns(tmp_path):
    sb3 = pytest.importorskip("benchmarks.minatar_sb3")
    path = tmp_path / "metrics.csv"
    path.write_text("step,episode,return,length\n90,1,2.0,90\n")
    assert sb3.keep_rows_to(path, 100, sb3.COLUMNS + sb3.DIAGNOSTICS) == 1
    log = sb3.EpisodeLog(path, episodes=1)
    log.locals = {"infos": [{"action_probs": [1.0, 0.0], "episode": {"r": 3.0, "l": 5}}]}
    log._on_step()
    assert path.read_text().splitlines() == [
        "step,episode,return,length",
        "90,1,2.0,90",
        "0,2,3.0,5",
    ]
