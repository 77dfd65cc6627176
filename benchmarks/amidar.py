"""A short PSADPG vs DQN run on Amidar (the paper's Figure 4, at CPU scale).

The paper trains for about 4000 episodes; on two shared CPU cores a Nature-DQN
update costs tens of milliseconds, so this runs ``--steps`` env steps per
algorithm (Atari defaults of ``agents.config.atari_overrides``, epsilon
annealed over the first half of the run, learning from step ``--learning-starts``)
and reports env steps/s, the training mean return (true game scores) and a
short greedy evaluation.

    python benchmarks/amidar.py --steps 40000 --env ALE/Amidar-v5
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # `benchmarks` as a script

from agents.evaluate import MAX_EVAL_STEPS
from agents.plot import plot_runs
from agents.train import default_out
from benchmarks.runner import eval_command, run_parts, train_command


def commands(algo: str, args: argparse.Namespace) -> Iterator[list[str]]:
    """Train ``algo`` (resuming its run), then evaluate it greedily."""
    flags = ["--learning-starts", str(args.learning_starts), "--eps-steps", str(args.steps // 2)]
    if train := train_command(algo, args.env, [args.seed], args.out, args.steps, flags):
        yield train
    run = default_out(algo, args.env, args.seed, args.out)
    if evaluation := eval_command(run, "greedy", args.eval_episodes, MAX_EVAL_STEPS):
        yield evaluation


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="ALE/Amidar-v5")
    parser.add_argument("--steps", type=int, default=40_000)
    parser.add_argument("--learning-starts", type=int, default=5_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-episodes", type=int, default=3)
    parser.add_argument("--algos", nargs="+", default=["psadpg", "dqn"])
    parser.add_argument("--out", type=Path, default=Path("runs/amidar"))
    args = parser.parse_args()
    if failed := run_parts({algo: commands(algo, args) for algo in args.algos})[1]:
        sys.exit(f"failed: {', '.join(failed)}")
    dirs = [default_out(algo, args.env, args.seed, args.out) for algo in args.algos]
    lines = [
        f"{args.env}, {args.steps} env steps per algorithm (agent steps, 4 frames each), "
        f"seed {args.seed}, learning starts {args.learning_starts}, epsilon 1 -> 0.01 over "
        f"{args.steps // 2} steps; greedy evaluation {args.eval_episodes} episodes.",
        "",
        "| algorithm | env steps/s | episodes | final training mean return (true score) "
        "| greedy eval return |",
        "|---|---|---|---|---|",
    ]
    for algo, out in zip(args.algos, dirs, strict=True):
        s = json.loads((out / "summary.json").read_text())
        e = json.loads((out / "eval_greedy.json").read_text())
        mean = s["final_mean_return_100"]
        lines.append(
            f"| {algo} | {s['env_steps_per_s']:.1f} | {s['episodes']} "
            f"| {'n/a' if mean is None else f'{mean:.1f}'} "
            f"| {e['mean_return']:.1f} +- {e['std_return']:.1f} |"
        )
    report = "\n".join(lines) + "\n"
    (args.out / "results.md").write_text(report)
    print(report)
    try:
        plot_runs(dirs, args.out / "amidar.png", title=f"{args.env} (short CPU run)")
    except ValueError as exc:  # no finished episode
        print(f"no figure: {exc}")


if __name__ == "__main__":
    main()
