"""``saei-eval DIR [--episodes N] [--mode greedy|sample] [--seed S]``

Loads ``DIR/checkpoint.pt`` and runs the policy on the *task* env (no
surrogate wrapper, no exploration): for PSADPG the deployed policy is
``saei.TaskPolicy(mu, mode)`` (``greedy``: argmax of mu(s); ``sample``: a ~ mu(s));
for DQN ``greedy`` is argmax q(s) and ``sample`` is epsilon-greedy with the
final training epsilon. Prints mean and std of the episode returns (true
scores on Atari) and writes them to ``DIR/eval_MODE.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

from agents.envs import ActionSpaceError, EnvSpecError, make_task_env
from agents.loop import CheckpointError, config_from_checkpoint, load_checkpoint, make_agent


def evaluate(
    run_dir: str | Path, episodes: int = 100, mode: str = "greedy", seed: int | None = None
) -> dict[str, Any]:
    """Evaluate the checkpoint in ``run_dir``; returns mean, std and the returns.

    Args:
        run_dir: a run directory with ``checkpoint.pt``.
        episodes: number of evaluation episodes.
        mode: ``greedy`` or ``sample``.
        seed: seeds the eval env (episode k uses the stream started at ``seed``)
            and the policy's sampling; default: the training seed + 10000.

    Example:
        >>> import tempfile
        >>> from agents.config import make_config
        >>> from agents.loop import Trainer
        >>> cfg = make_config("psadpg", total_steps=200, learning_starts=100, checkpoint_every=0)
        >>> with tempfile.TemporaryDirectory() as d:
        ...     _ = Trainer("psadpg", cfg, d, progress=False).run()
        ...     result = evaluate(d, episodes=1)
        >>> result["episodes"], result["mode"]
        (1, 'greedy')
    """
    if mode not in ("greedy", "sample"):
        raise ValueError(f"mode must be 'greedy' or 'sample', got {mode!r}")
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    run_dir = Path(run_dir)
    ckpt = load_checkpoint(run_dir / "checkpoint.pt")
    cfg = config_from_checkpoint(ckpt)
    torch.set_num_threads(cfg.torch_threads)
    env = make_task_env(cfg.env_id)
    agent = make_agent(ckpt["algo"], cfg, env)
    try:
        agent.load_state_dict(ckpt["agent"], optimizers=False)
    except (KeyError, RuntimeError, ValueError) as exc:
        raise CheckpointError(f"checkpoint {run_dir} does not fit its own config: {exc}") from None
    seed = cfg.seed + 10_000 if seed is None else seed
    policy = agent.task_policy(mode, seed=seed)
    returns: list[float] = []
    lengths: list[int] = []
    obs, _ = env.reset(seed=seed)
    for _ in range(episodes):
        total, length, done = 0.0, 0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(policy(obs))
            total += float(reward)
            length += 1
            done = terminated or truncated
        returns.append(total)
        lengths.append(length)
        obs, _ = env.reset()
    env.close()
    arr = np.asarray(returns)
    return {
        "algo": ckpt["algo"],
        "env_id": cfg.env_id,
        "mode": mode,
        "episodes": episodes,
        "seed": seed,
        "trained_steps": int(ckpt["loop"]["step"]),
        "mean_return": float(arr.mean()),
        "std_return": float(arr.std()),
        "mean_length": float(np.mean(lengths)),
        "returns": returns,
    }


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``saei-eval``; returns the exit status.

    Example:
        >>> main(["no/such/run"])  # prints one error line to stderr
        2
    """
    parser = argparse.ArgumentParser(prog="saei-eval", description="Evaluate a saei-train run.")
    parser.add_argument("dir", type=Path, help="run directory (with checkpoint.pt)")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--mode", choices=("greedy", "sample"), default="greedy")
    parser.add_argument("--seed", type=int, default=None)
    args = parser.parse_args(argv)
    try:
        result = evaluate(args.dir, args.episodes, args.mode, args.seed)
    except (CheckpointError, EnvSpecError, ActionSpaceError, ValueError) as exc:
        print(f"saei-eval: error: {exc}", file=sys.stderr)
        return 2
    (args.dir / f"eval_{args.mode}.json").write_text(json.dumps(result, indent=2) + "\n")
    print(
        f"{result['algo']} {result['env_id']} ({result['trained_steps']} steps), {args.mode}: "
        f"mean return {result['mean_return']:.2f} +- {result['std_return']:.2f} "
        f"over {args.episodes} episodes"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
