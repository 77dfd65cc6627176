"""A short PSADPG vs DQN run on Amidar (the paper's Figure 4, at CPU scale), resumable.

``--steps`` env steps per algorithm (``atari_overrides``, epsilon annealed over the first
half), then a short greedy evaluation; ``OUT/results.md`` has the table, ``OUT/amidar.png``
the curves.

    python benchmarks/amidar.py --steps 40000 --env ALE/Amidar-v5
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # `benchmarks` as a script

from agents.train import default_out
from benchmarks.runner import part_commands, run_parts, runs_report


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
    flags = ["--learning-starts", str(args.learning_starts), "--eps-steps", str(args.steps // 2)]
    parts = {
        algo: part_commands(
            algo, args.env, [args.seed], args.out, args.steps, flags, episodes=args.eval_episodes
        )
        for algo in args.algos
    }
    if failed := run_parts(parts)[1]:
        sys.exit(f"failed: {', '.join(failed)}")
    runs = {algo: [default_out(algo, args.env, args.seed, args.out)] for algo in args.algos}
    head = f"{args.env} (short CPU run), {args.steps} env steps per algorithm (agent steps, 4 "
    head += f"frames each), seed {args.seed}, learning starts {args.learning_starts}, epsilon "
    head += (
        f"1 -> 0.01 over {args.steps // 2} steps; greedy evaluation: {args.eval_episodes} episodes."
    )
    print(runs_report(runs, args.steps, args.eval_episodes, head, args.out / "amidar.png"))


if __name__ == "__main__":
    main()
