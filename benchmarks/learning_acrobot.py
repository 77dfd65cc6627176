"""PSADPG vs DQN on Acrobot-v1 with the paper's settings (the paper's Figure 3).

Each run is ``saei-train`` in a subprocess (200000 steps by default, epsilon
annealed over the first 100000), then ``saei-eval`` with 100 greedy episodes.
Finished runs are skipped, so the script can be re-run to add seeds or to
re-aggregate. Runs are done in the order seed 0 of every variant, then seed
1, ..., so a partial sweep still compares all variants.

    python benchmarks/learning_acrobot.py --seeds 0 1 2 3 4 \
        --variants psadpg:expected psadpg:concat dqn --out runs/learning_acrobot

Writes ``OUT/results.md`` (a table) and ``OUT/learning_acrobot.png``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from agents.plot import plot_runs


def run_name(variant: str, seed: int) -> str:
    return f"{variant.replace(':', '_')}_seed{seed}"


def train_argv(variant: str, seed: int, steps: int, out: Path) -> list[str]:
    algo, _, critic = variant.partition(":")
    argv = [sys.executable, "-m", "agents.train", algo, "--env", "Acrobot-v1"]
    argv += ["--seed", str(seed), "--total-steps", str(steps), "--out", str(out), "--no-progress"]
    if critic:
        argv += ["--critic", critic]
    return argv


def finished(out: Path, steps: int) -> bool:
    s = out / "summary.json"
    if not s.is_file():
        return False
    data = json.loads(s.read_text())
    return bool(data.get("complete")) and data.get("total_steps") == steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument(
        "--variants", nargs="+", default=["psadpg:expected", "psadpg:concat", "dqn"]
    )
    parser.add_argument("--steps", type=int, default=200_000)
    parser.add_argument("--eval-episodes", type=int, default=100)
    parser.add_argument("--out", type=Path, default=Path("runs/learning_acrobot"))
    parser.add_argument("--report-only", action="store_true", help="only aggregate finished runs")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)

    if not args.report_only:
        for seed in args.seeds:
            for variant in args.variants:
                out = args.out / run_name(variant, seed)
                if not finished(out, args.steps):
                    resume = (out / "checkpoint.pt").exists()
                    argv = train_argv(variant, seed, args.steps, out) + (
                        ["--resume"] if resume else []
                    )
                    t = time.time()
                    subprocess.run(argv, check=True)
                    print(
                        f"[{time.strftime('%H:%M:%S')}] {out.name}: {time.time() - t:.0f}s",
                        flush=True,
                    )
                if not (out / "eval_greedy.json").is_file():
                    subprocess.run(
                        [sys.executable, "-m", "agents.evaluate", str(out),
                         "--episodes", str(args.eval_episodes), "--mode", "greedy"],
                        check=True,
                    )  # fmt: skip

    lines = [
        f"Acrobot-v1, {args.steps} env steps per run, paper settings; greedy evaluation: "
        f"{args.eval_episodes} episodes.",
        "",
        "| variant | seeds | training mean_return_100 at the end (mean +- std) "
        "| greedy eval return (mean +- std over seeds) | per seed (train / eval) | env steps/s |",
        "|---|---|---|---|---|---|",
    ]
    dirs = []
    for variant in args.variants:
        train, evals, rates, per = [], [], [], []
        for seed in args.seeds:
            out = args.out / run_name(variant, seed)
            if not finished(out, args.steps) or not (out / "eval_greedy.json").is_file():
                continue
            dirs.append(out)
            s = json.loads((out / "summary.json").read_text())
            e = json.loads((out / "eval_greedy.json").read_text())
            train.append(s["final_mean_return_100"])
            evals.append(e["mean_return"])
            rates.append(s["env_steps_per_s"])
            per.append(f"{seed}: {train[-1]:.1f} / {evals[-1]:.1f}")
        if not train:
            continue
        lines.append(
            f"| {variant} | {len(train)} | {np.mean(train):.1f} +- {np.std(train):.1f} "
            f"| {np.mean(evals):.1f} +- {np.std(evals):.1f} | {'; '.join(per)} "
            f"| {np.mean(rates):.0f} |"
        )
    report = "\n".join(lines) + "\n"
    (args.out / "results.md").write_text(report)
    print(report)
    if dirs:
        plot_runs(dirs, args.out / "learning_acrobot.png", title="Acrobot-v1 (paper settings)")
        print(f"figure: {args.out / 'learning_acrobot.png'}")


if __name__ == "__main__":
    main()
