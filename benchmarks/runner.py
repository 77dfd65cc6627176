"""Benchmark parts: commands that resume where their runs stand, run ``jobs`` at a time.

A part is a name and the commands that bring its runs to their budget, run
in order: one ``saei-train ... --resume`` (a learner's seeds batched in one
process; see :func:`train_command`), or a script that resumes through SB3's
own checkpoints, then the evaluations (:func:`eval_command`). Re-running a
benchmark runs only what is missing. :func:`run_parts` runs parts in
parallel threads, each command one ``subprocess.run``. A Ctrl-C reaches
every command, as they share the terminal's process group, and
``saei-train`` saves its checkpoints on it.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import json
import shlex
import subprocess
import sys
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from agents.train import default_out


def read_json(path: Path) -> Any:
    """The JSON in ``path``; ``None`` when there is no such file."""
    return json.loads(path.read_text()) if path.is_file() else None


def trained_steps(run: Path) -> int:
    """The steps a run's last invocation reached (``summary.json``); 0 before it has one."""
    summary = read_json(run / "summary.json")
    return int(summary["total_steps"]) if summary else 0


def train_command(
    algo: str,
    env_id: str,
    seeds: Sequence[int],
    out: Path,
    steps: int,
    flags: Sequence[str] = (),
    options: Sequence[str] = (),
) -> list[str] | None:
    """The ``saei-train`` command that takes the runs of ``seeds`` in ``out`` to ``steps``.

    ``None`` when every run is there already; ``--resume`` when every run has
    a checkpoint; else a fresh start with the config ``flags`` (and
    ``--overwrite`` when a run was killed before its first checkpoint).
    ``options`` (``--compile MODE``, ...) go to every invocation.

    Example:
        >>> argv = train_command("dqn", "CartPole-v1", [0, 1], Path("x"), 1000, ["--lr", "0.1"])
        >>> shlex.join(argv[4:])
        '--env CartPole-v1 --seeds 0 1 --out x --total-steps 1000 --no-progress --lr 0.1'
    """
    runs = [default_out(algo, env_id, s, out) for s in seeds]
    if all(trained_steps(run) >= steps for run in runs):
        return None
    argv = [sys.executable, "-m", "agents.train", algo, "--env", env_id, "--seeds"]
    argv += [*map(str, seeds), "--out", str(out), "--total-steps", str(steps), "--no-progress"]
    if all((run / "checkpoint.pt").is_file() for run in runs):
        return [*argv, "--resume", *options]
    return [*argv, *flags, *options, *(["--overwrite"] if any(r.exists() for r in runs) else [])]


def evaluated(run: Path, mode: str, episodes: int, max_steps: int) -> bool:
    """Whether ``run/eval_MODE.json`` holds ``episodes`` episodes cut at ``max_steps`` of the
    run where it stands (``saei-eval`` writes it; so does ``minatar_sb3.py``)."""
    found = read_json(run / f"eval_{mode}.json")
    wanted = (trained_steps(run), episodes, max_steps)
    return bool(found) and (found["trained_steps"], found["episodes"], found["max_steps"]) == wanted


def eval_command(run: Path, mode: str, episodes: int, max_steps: int) -> list[str] | None:
    """The ``saei-eval`` command for ``run``; ``None`` when :func:`evaluated` already."""
    if evaluated(run, mode, episodes, max_steps):
        return None
    argv = [sys.executable, "-m", "agents.evaluate", str(run), "--mode", mode]
    return [*argv, "--episodes", str(episodes), "--max-steps", str(max_steps)]


def _run_part(name: str, commands: Iterable[Sequence[str]], logs: Path | None) -> float | None:
    """Run ``commands`` in order, each made once the one before has ended; the wall seconds,
    or ``None`` at the first that fails."""
    start = time.perf_counter()
    log = logs / f"{name.replace(' ', '_')}.log" if logs else None
    with open(log, "a") if log else contextlib.nullcontext() as out:
        for argv in commands:
            print(f"[{name}] $ {shlex.join(['python', *argv[1:]])}", flush=True)
            done = subprocess.run(argv, stdout=out, stderr=subprocess.STDOUT if out else None)
            if done.returncode:
                print(f"[failed] {name}", flush=True)
                return None
    print(f"[done] {name}: {time.perf_counter() - start:.0f} s", flush=True)
    return time.perf_counter() - start


def run_parts(
    parts: Mapping[str, Iterable[Sequence[str]]], jobs: int = 1, logs: Path | None = None
) -> tuple[dict[str, float], list[str]]:
    """Run each part's commands, ``jobs`` parts at a time, starting them in the order given.

    A part stops at its first failing command. With ``logs`` a part's output
    goes to ``logs/NAME.log``. On Ctrl-C no further part starts, the running
    commands end (interrupted too), then ``KeyboardInterrupt`` goes on. Parts
    run in worker threads even with ``jobs=1``: in the main thread,
    ``subprocess.run`` kills its command 0.25 s after a Ctrl-C, mid-save.

    Returns:
        The wall seconds of each part that ended well, and the names of those that failed.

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
