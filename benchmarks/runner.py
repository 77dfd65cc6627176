"""Benchmark parts, each commands that resume where its runs stand, run ``jobs`` at a time;
and the tables the benchmarks' reports share.

A part's commands run in order: one ``saei-train ... --resume`` for a learner's seeds (or a
script that resumes through SB3's own checkpoints), then its evaluations. Re-running a
benchmark runs only what is missing. A Ctrl-C reaches every command (they share the
terminal's process group); ``saei-train`` saves its checkpoints on it.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import json
import math
import shlex
import signal
import subprocess
import sys
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.evaluate import MAX_EVAL_STEPS
from agents.plot import plot_runs
from agents.train import default_out

MODES = ("greedy", "sample")  # the evaluations of a MinAtar run


def read_json(path: Path) -> Any:
    """The JSON in ``path``; ``None`` when there is no such file."""
    return json.loads(path.read_text()) if path.is_file() else None


def trained_steps(run: Path) -> int:
    """The steps a run's last invocation reached (``summary.json``); 0 before it has one."""
    summary = read_json(run / "summary.json")
    return int(summary["total_steps"]) if summary else 0


def evaluated(run: Path, mode: str, episodes: int, max_steps: int) -> bool:
    """Whether ``run/eval_MODE.json`` holds ``episodes`` episodes cut at ``max_steps`` of
    the run where it stands."""
    found = read_json(run / f"eval_{mode}.json")
    wanted = (trained_steps(run), episodes, max_steps)
    return bool(found) and (found["trained_steps"], found["episodes"], found["max_steps"]) == wanted


def part_commands(
    algo: str,
    env_id: str,
    seeds: Sequence[int],
    out: Path,
    steps: int,
    flags: Sequence[str] = (),
    options: Sequence[str] = (),
    modes: Sequence[str] = ("greedy",),
    episodes: int = 10,
    max_steps: int = MAX_EVAL_STEPS,
) -> Iterator[list[str]]:
    """The ``saei-train`` that takes the runs of ``seeds`` in ``out`` to ``steps`` (``--resume``
    when all have a checkpoint, else a fresh start with the config ``flags``; ``options``
    always), then ``saei-eval`` of each run and mode not :func:`evaluated` once it has run.

    Example:
        >>> argv = next(part_commands("dqn", "CartPole-v1", [0, 1], Path("x"), 9, ["--lr", "1"]))
        >>> shlex.join(argv[4:])
        '--env CartPole-v1 --seeds 0 1 --out x --total-steps 9 --no-progress --lr 1'
    """
    runs = [default_out(algo, env_id, s, out) for s in seeds]
    if any(trained_steps(run) < steps for run in runs):
        argv = [sys.executable, "-m", "agents.train", algo, "--env", env_id, "--seeds"]
        argv += [*map(str, seeds), "--out", str(out), "--total-steps", str(steps), "--no-progress"]
        if all((run / "checkpoint.pt").is_file() for run in runs):
            yield [*argv, "--resume", *options]
        else:
            fresh = ["--overwrite"] if any(run.exists() for run in runs) else []
            yield [*argv, *flags, *options, *fresh]
    for run in runs:
        for mode in modes:
            if not evaluated(run, mode, episodes, max_steps):
                argv = [sys.executable, "-m", "agents.evaluate", str(run), "--mode", mode]
                yield [*argv, "--episodes", str(episodes), "--max-steps", str(max_steps)]


def ended_by(code: int) -> str:
    """How a command that exited with the non-zero ``code`` ended: ``interrupted (SIGTERM)``
    for a signal (``-15``, or ``143`` from a command that saved and exited as ``saei-train``
    and ``minatar_sb3.py`` do; such a part resumes on a rerun), else ``failed (exit N)``.

    Example:
        >>> ended_by(143), ended_by(-2), ended_by(3)
        ('interrupted (SIGTERM)', 'interrupted (SIGINT)', 'failed (exit 3)')
    """
    signum = -code if code < 0 else code - 128
    if signum in {s.value for s in signal.Signals}:
        return f"interrupted ({signal.Signals(signum).name})"
    return f"failed (exit {code})"


def _run_part(name: str, commands: Iterable[Sequence[str]], logs: Path | None) -> float | None:
    """Run ``commands`` in order; the wall seconds, or ``None`` at the first that fails."""
    start, log = time.perf_counter(), logs / f"{name.replace(' ', '_')}.log" if logs else None
    with open(log, "a") if log else contextlib.nullcontext() as out:
        for argv in commands:
            print(f"[{name}] $ {shlex.join(['python', *argv[1:]])}", flush=True)
            merged = subprocess.STDOUT if out else None
            if code := subprocess.run(argv, stdout=out, stderr=merged).returncode:
                print(f"[{ended_by(code)}] {name}", flush=True)
                return None
    print(f"[done] {name}: {time.perf_counter() - start:.0f} s", flush=True)
    return time.perf_counter() - start


def run_parts(
    parts: Mapping[str, Iterable[Sequence[str]]], jobs: int = 1, logs: Path | None = None
) -> tuple[dict[str, float], list[str]]:
    """Run each part's commands, ``jobs`` parts at a time (output in ``logs/NAME.log``); the wall
    seconds of each part that ended well, and the names of those that failed or were
    interrupted (each printed as :func:`ended_by` says). On Ctrl-C no
    further part starts, then ``KeyboardInterrupt`` goes on. Threads even for ``jobs=1``: in
    the main thread, ``subprocess.run`` kills its command 0.25 s after a Ctrl-C, mid-save.

    Example:
        >>> ok, no = [sys.executable, "-c", "pass"], [sys.executable, "-c", "1/0"]
        >>> run_parts({"ok": [ok], "no": [no]})[1]
        [ok] $ python -c pass
        ...
        ['no']
    """
    if logs:
        logs.mkdir(parents=True, exist_ok=True)
    with concurrent.futures.ThreadPoolExecutor(jobs) as pool:
        try:
            took = list(pool.map(lambda kv: _run_part(kv[0], kv[1], logs), parts.items()))
        except KeyboardInterrupt:
            pool.shutdown(wait=True, cancel_futures=True)
            raise
    seconds = {name: t for name, t in zip(parts, took, strict=True) if t is not None}
    return seconds, [name for name in parts if name not in seconds]


def at_least_one(text: str) -> int:
    """An ``argparse`` type: an integer of at least 1."""
    if (value := int(text)) < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def mean_std(values: Iterable[float | None], digits: int = 2) -> str:
    """``mean ± std`` of the values that are numbers; one alone is itself, none ``n/a``.

    >>> mean_std([1.0, 2.0, math.nan]), mean_std([3.0, None], 1), mean_std([])
    ('1.50 ± 0.50', '3.0', 'n/a')
    """
    v = [x for x in values if x is not None and not math.isnan(x)]
    if len(v) < 2:
        return f"{v[0]:.{digits}f}" if v else "n/a"
    return f"{np.mean(v):.{digits}f} ± {np.std(v):.{digits}f}"


def markdown(header: str, rows: Iterable[Sequence[object]]) -> list[str]:
    """The lines of a markdown table; ``header`` its cells joined by `` | ``.

    >>> markdown("a | b", [[1, "x"]])
    ['| a | b |', '|---|---|', '| 1 | x |']
    """
    cells = [" | ".join(map(str, row)) for row in rows]
    return [f"| {header} |", "|" + "---|" * len(header.split(" | ")), *(f"| {c} |" for c in cells)]


def runs_report(
    runs: Mapping[str, Sequence[Path]], steps: int, episodes: int, head: str, figure: Path
) -> str:
    """``head`` and a row per variant of its runs trained to ``steps`` and evaluated greedily
    there with ``episodes``, into ``results.md`` beside ``figure``, which gets their curves
    (titled with ``head`` up to its first comma)."""
    rows, drawn = [], []
    for variant, dirs in runs.items():
        done = [d for d in dirs if trained_steps(d) == steps]
        if not (done := [d for d in done if evaluated(d, "greedy", episodes, MAX_EVAL_STEPS)]):
            continue
        drawn += done
        summary = [read_json(run / "summary.json") for run in done]
        train = [s["final_mean_return_100"] for s in summary]
        greedy = [read_json(run / "eval_greedy.json")["mean_return"] for run in done]
        per = "; ".join(
            f"{s['seed']}: {t:.1f} / {g:.1f}"
            for s, t, g in zip(summary, train, greedy, strict=True)
        )
        rows.append([variant, len(done), sum(s["episodes"] for s in summary), mean_std(train, 1)])
        rows[-1] += [mean_std(greedy, 1), per, f"{sum(s['env_steps_per_s'] for s in summary):.0f}"]
        rows[-1] += [f"{max(s['wall_time_s'] for s in summary):.0f} s"]
    header = "variant | seeds | episodes | training mean return of the last 100 (over seeds) | "
    header += "greedy eval (over seeds) | per seed (train / eval) | env steps/s | wall time"
    text = "\n".join([head, "", *markdown(header, rows)]) + "\n"
    (figure.parent / "results.md").write_text(text)
    try:
        plot_runs(drawn, figure, head.split(",")[0])
        return text + f"figure: {figure}"
    except ValueError as exc:  # no finished episode in any run
        return text + f"no figure: {exc}"
