"""PSADPG vs DQN on Acrobot-v1 with the paper's settings (the paper's Figure 3), resumable.

Each variant (``ALGO[:CRITIC]``) is one batched ``saei-train`` of its seeds, then 100 greedy
``saei-eval`` episodes per seed; ``--jobs N`` trains N variants at once. ``OUT/results.md``
has the table, ``OUT/learning_acrobot.png`` the curves.

    python benchmarks/learning_acrobot.py --seeds 0 1 2 3 4 \\
        --variants psadpg:concat dqn --out runs/learning_acrobot
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # `benchmarks` as a script

from agents.train import default_out
from benchmarks.runner import part_commands, run_parts, runs_report

ENV = "Acrobot-v1"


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
    runs, parts = {}, {}
    for variant in args.variants:
        algo, _, critic = variant.partition(":")
        out = args.out / variant.replace(":", "_")
        flags = ["--critic", critic] if critic else []
        parts[variant] = part_commands(
            algo, ENV, args.seeds, out, args.steps, flags, episodes=args.eval_episodes
        )
        runs[variant] = [default_out(algo, ENV, s, out) for s in args.seeds]
    if not args.report_only:
        run_parts(parts, args.jobs)
    head = f"{ENV} (paper settings), {args.steps} env steps per run; greedy evaluation: "
    head += f"{args.eval_episodes} episodes."
    print(
        runs_report(runs, args.steps, args.eval_episodes, head, args.out / "learning_acrobot.png")
    )


if __name__ == "__main__":
    main()
