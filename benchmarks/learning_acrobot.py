"""PSADPG vs DQN on Acrobot-v1 with the paper's settings (the paper's Figure 3).

Each variant is one batched ``saei-train ALGO --seeds ...`` (all its seeds in
one process, 200000 steps each by default, epsilon annealed over the first
100000), then ``saei-eval`` with 100 greedy episodes per seed, through
:mod:`benchmarks.runner`: a variant whose runs hold checkpoints is continued
with ``--resume``, finished and evaluated runs are skipped, so the script can
be re-run after an interruption or to re-aggregate; ``--jobs N`` trains N
variants at once.

    python benchmarks/learning_acrobot.py --seeds 0 1 2 3 4 \
        --variants psadpg:concat dqn --out runs/learning_acrobot

Writes ``OUT/results.md`` (a table) and ``OUT/learning_acrobot.png`` (mean and
min-max band across seeds, one curve per variant).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # `benchmarks` as a script

from agents.evaluate import MAX_EVAL_STEPS
from agents.plot import plot_runs
from agents.train import default_out
from benchmarks.runner import eval_command, evaluated, run_parts, train_command, trained_steps


def variant_dirs(variant: str, seeds: list[int], out: Path) -> list[Path]:
    algo, _, critic = variant.partition(":")
    return [default_out(algo, "Acrobot-v1", s, out / variant.replace(":", "_")) for s in seeds]


def commands(variant: str, args: argparse.Namespace) -> Iterator[list[str]]:
    """Train ``variant``'s seeds (resuming them), then evaluate each run greedily."""
    algo, _, critic = variant.partition(":")
    out = args.out / variant.replace(":", "_")
    flags = ["--critic", critic] if critic else []
    if train := train_command(algo, "Acrobot-v1", args.seeds, out, args.steps, flags):
        yield train
    for run in variant_dirs(variant, args.seeds, args.out):
        if evaluation := eval_command(run, "greedy", args.eval_episodes, MAX_EVAL_STEPS):
            yield evaluation


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--variants", nargs="+", default=["psadpg:concat", "dqn"])
    parser.add_argument("--steps", type=int, default=200_000)
    parser.add_argument("--eval-episodes", type=int, default=100)
    parser.add_argument("--out", type=Path, default=Path("runs/learning_acrobot"))
    parser.add_argument("--report-only", action="store_true", help="only aggregate finished runs")
    parser.add_argument("--jobs", type=int, default=1, help="variants trained at once")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.report_only:
        run_parts({v: commands(v, args) for v in args.variants}, args.jobs)

    lines = [
        f"Acrobot-v1, {args.steps} env steps per run, paper settings; greedy evaluation: "
        f"{args.eval_episodes} episodes.",
        "",
        "| variant | seeds | training mean_return_100 at the end (mean +- std) "
        "| greedy eval return (mean +- std over seeds) | per seed (train / eval) "
        "| env steps/s (all seeds) | wall time |",
        "|---|---|---|---|---|---|---|",
    ]
    dirs = []
    for variant in args.variants:
        train_r, evals, per, rate, wall = [], [], [], 0.0, 0.0
        for seed, run in zip(args.seeds, variant_dirs(variant, args.seeds, args.out), strict=True):
            done = trained_steps(run) == args.steps  # the table is of runs of --steps
            if not (done and evaluated(run, "greedy", args.eval_episodes, MAX_EVAL_STEPS)):
                continue
            dirs.append(run)
            s = json.loads((run / "summary.json").read_text())
            e = json.loads((run / "eval_greedy.json").read_text())
            train_r.append(s["final_mean_return_100"])
            evals.append(e["mean_return"])
            rate += s["env_steps_per_s"]
            wall = s["wall_time_s"]
            per.append(f"{seed}: {train_r[-1]:.1f} / {evals[-1]:.1f}")
        if not train_r:
            continue
        lines.append(
            f"| {variant} | {len(train_r)} | {np.mean(train_r):.1f} +- {np.std(train_r):.1f} "
            f"| {np.mean(evals):.1f} +- {np.std(evals):.1f} | {'; '.join(per)} "
            f"| {rate:.0f} | {wall:.0f} s |"
        )
    report = "\n".join(lines) + "\n"
    (args.out / "results.md").write_text(report)
    print(report)
    if dirs:
        plot_runs(dirs, args.out / "learning_acrobot.png", title="Acrobot-v1 (paper settings)")
        print(f"figure: {args.out / 'learning_acrobot.png'}")


if __name__ == "__main__":
    main()
