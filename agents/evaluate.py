"""``saei-eval DIR [--episodes N] [--mode greedy|sample] [--seed S] [--max-steps T]``

Loads ``DIR/checkpoint.pt`` (onto the CPU) and runs the policy without exploration, acting as
in training: PSADPG emits mu(s) into ``saei.SurrogateProbabilityEnv`` with ``sampling=MODE``
(``greedy``: argmax of mu(s); ``sample``: a ~ mu(s)); DQN acts on the task env, ``greedy``
argmax q(s) and ``sample`` epsilon-greedy with the final training epsilon. Episodes are cut at
``--max-steps`` (default 27000, ALE's 108000-frame cap at frame skip 4: MinAtar's envs have no
time limit). Prints mean and std of the returns, then writes them to ``DIR/eval_MODE.json``,
with how often the task env received each of its actions (``action_counts``).

Exit status: 0 done; 2 bad input or a result that could not be written (one line on stderr;
the result is printed first).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import torch

from agents.base import Agent
from agents.checkpoint import CheckpointError, atomic_write_bytes, load_checkpoint
from agents.config import RUN_NAME, SEED_BOUND, ConfigError
from agents.envs import make_task_env
from agents.loop import make_agent
from agents.rundir import os_error_reason
from agents.train import INPUT_ERRORS
from saei.evaluation import run_episodes

#: Default episode cap of :func:`evaluate`: ALE's 108000 frames at frame skip 4.
MAX_EVAL_STEPS = 27_000


def default_seed(training_seed: int, episodes: int) -> int:
    """The evaluation seed of a run trained with ``training_seed``: 10000 + that seed x episodes.

    Each training seed gets its own block of ``episodes`` reset seeds, so the runs of neighbouring
    seeds are scored on different episodes (with ``10000 + seed`` they shared all but one).
    Wrapped so that every episode's reset seed (``seed + k``) stays below ``2**32``.

    Example:
        >>> default_seed(0, 10), default_seed(1, 10), default_seed(3, 100)
        (10000, 10010, 10300)
        >>> default_seed(2**32 - 1, 2)
        10000
    """
    return (10_000 + training_seed * episodes) % (SEED_BOUND - episodes + 1)


class ActionCounts(gym.Wrapper[Any, Any, Any, Any]):
    """Counts the actions a ``Discrete`` env receives (Gymnasium's wrappers record returns only).

    The counts are the agent's decisions: what the env repeats below itself (Atari's frame
    skip, its no-op starts) is not counted.

    Example:
        >>> env = ActionCounts(gym.make("CartPole-v1"))
        >>> _ = env.reset(seed=0)
        >>> for action in (1, 1, 0):
        ...     _ = env.step(action)
        >>> env.counts.tolist()
        [1, 2]
        >>> env.step(2)
        Traceback (most recent call last):
        ...
        ValueError: 2 is not an action of Discrete(2)
    """

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        super().__init__(env)
        space = env.action_space
        if not isinstance(space, gym.spaces.Discrete):
            raise TypeError(f"ActionCounts needs a Discrete action space, got {space}")
        self.start = int(space.start)
        self.counts = np.zeros(int(space.n), dtype=np.int64)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        if not self.action_space.contains(action):
            raise ValueError(f"{action!r} is not an action of {self.action_space}")
        self.counts[int(action) - self.start] += 1
        return self.env.step(action)


def _checkpoint_path(run_dir: Path) -> Path:
    """``run_dir/checkpoint.pt``, after checking it is a file the OS lets us reach."""
    path = run_dir / "checkpoint.pt"
    try:
        if path.is_dir():
            raise CheckpointError(f"{path} is a directory, not a checkpoint file")
        if path.exists():
            return path
    except OSError as exc:
        raise CheckpointError(f"cannot read {path}: {os_error_reason(exc)}") from None
    runs = sorted(str(p) for p in run_dir.glob("*") if p.is_dir() and RUN_NAME.match(p.name))
    batch = f": {run_dir} holds the runs of a batch; evaluate one at a time: {' '.join(runs)}"
    raise CheckpointError(f"no checkpoint at {path}" + (batch if runs else ""))


def load_run(run_dir: str | Path) -> tuple[Agent, dict[str, Any], gym.Env[Any, Any]]:
    """The agent of ``run_dir``'s checkpoint (its networks, one seed), the checkpoint, the task env.

    Raises:
        CheckpointError: no readable checkpoint, or one whose contents do not fit.

    Example:
        >>> load_run("no/such/run")
        Traceback (most recent call last):
        ...
        agents.checkpoint.CheckpointError: no checkpoint at no/such/run/checkpoint.pt
    """
    run_dir = Path(run_dir)
    ckpt = load_checkpoint(_checkpoint_path(run_dir))
    cfg = ckpt["config"]
    torch.set_num_threads(cfg.torch_threads)
    task_env = make_task_env(cfg.env_id)
    agent = make_agent(ckpt["algo"], cfg, [cfg.seed], task_env)
    try:
        agent.load_state_dicts([ckpt["agent"]], optimizers=False)
    except (KeyError, RuntimeError, ValueError, TypeError) as exc:
        # PyTorch lists one problem a line: the first, on one line
        lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
        more = f" (and {len(lines) - 2} more)" if len(lines) > 2 else ""
        problem = " ".join(lines[:2]) + more if lines else type(exc).__name__
        raise CheckpointError(
            f"checkpoint {run_dir} does not fit its own config: {problem}"
        ) from None
    return agent, ckpt, task_env


def evaluate(
    run_dir: str | Path,
    episodes: int = 100,
    mode: str = "greedy",
    seed: int | None = None,
    max_steps: int = MAX_EVAL_STEPS,
) -> dict[str, Any]:
    """Evaluate the checkpoint in ``run_dir``: mean, std, the returns and the action counts.

    Args:
        mode: ``greedy`` or ``sample``.
        seed: episode k starts at ``env.reset(seed=seed + k)``; also seeds the policy's
            sampling; default :func:`default_seed`.
        max_steps: episodes are cut after this many steps; ``cut_episodes`` counts them.

    Raises:
        CheckpointError: no readable checkpoint, or one whose contents do not fit.
        ConfigError: ``episodes``, ``mode``, ``seed`` or ``max_steps`` out of range.

    Example:
        >>> evaluate("no/such/run", episodes=0)
        Traceback (most recent call last):
        ...
        agents.config.ConfigError: episodes must be >= 1, got 0
    """
    if mode not in ("greedy", "sample"):
        raise ConfigError(f"mode must be 'greedy' or 'sample', got {mode!r}")
    if episodes < 1:
        raise ConfigError(f"episodes must be >= 1, got {episodes}")
    if seed is not None and not 0 <= seed <= SEED_BOUND - episodes:
        raise ConfigError(
            f"seed must be in [0, 2**32 - episodes] = [0, {SEED_BOUND - episodes}] "
            f"(episode k is reset with seed + k), got {seed}"
        )
    if max_steps < 1:
        raise ConfigError(f"max_steps must be >= 1, got {max_steps}")
    agent, ckpt, task_env = load_run(run_dir)
    cfg = ckpt["config"]
    counted = ActionCounts(task_env)
    env = agent.wrap_env(counted, sampling=mode)
    seed = default_seed(cfg.seed, episodes) if seed is None else seed
    policy = agent.eval_policy(mode, seed=seed)
    played = run_episodes(env, lambda obs, _: policy(obs), episodes, seed=seed, max_steps=max_steps)
    env.close()
    return {
        "algo": ckpt["algo"],
        "env_id": cfg.env_id,
        "mode": mode,
        "episodes": episodes,
        "seed": seed,
        "trained_steps": int(ckpt["loop"]["step"]),
        "mean_return": float(np.mean(played.returns)),
        "std_return": float(np.std(played.returns)),
        "mean_length": float(np.mean(played.lengths)),
        "max_steps": max_steps,
        "cut_episodes": played.cut,
        "returns": played.returns,
        "action_counts": counted.counts.tolist(),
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
    parser.add_argument("--max-steps", type=int, default=MAX_EVAL_STEPS, help="episode cap")
    args = parser.parse_args(argv)
    try:
        result = evaluate(args.dir, args.episodes, args.mode, args.seed, args.max_steps)
    except INPUT_ERRORS as exc:
        print(f"saei-eval: error: {exc}", file=sys.stderr)
        return 2
    cut = result["cut_episodes"]
    print(
        f"{result['algo']} {result['env_id']} ({result['trained_steps']} steps), {args.mode}: "
        f"mean return {result['mean_return']:.2f} +- {result['std_return']:.2f} "
        f"over {args.episodes} episodes"
        + (f" ({cut} cut at {args.max_steps} steps)" if cut else "")
    )
    path = args.dir / f"eval_{args.mode}.json"
    try:
        atomic_write_bytes(path, (json.dumps(result, indent=2) + "\n").encode())
    except OSError as exc:
        print(f"saei-eval: error: could not write {path}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
