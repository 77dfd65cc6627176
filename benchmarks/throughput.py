"""Env steps/s while training: ours (DQN, PSADPG; 1 and K seeds batched) vs SB3's DQN.

Acrobot-v1, one setting for all (64 tanh units, batch 32, an update per step from step 1000,
replay 50000, target copies every 1000, Adam 5e-4, Huber and clipping at 10 for the DQNs,
epsilon 1 -> 0.02 over 100000 steps, one torch thread), ``--repeats`` interleaved rounds in
this process, medians; ours once per ``--compile`` mode, with the compile time apart.
``--atari``: Amidar, the env alone and each learner acting only and training. ``--minatar``:
MinAtar Breakout, its preset, K seeds batched.

    python benchmarks/throughput.py --steps 10000 --repeats 3 --seeds 5 --max-seeds 20
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # `benchmarks` as a script

from agents.config import atari_overrides, make_config, minatar_overrides
from agents.envs import make_task_env
from agents.loop import COMPILE_MODES, Trainer
from agents.replay import Batch
from benchmarks.runner import markdown


@dataclasses.dataclass
class Rate:
    """One run: env steps/s over the whole run, and the first update's seconds (its compile)."""

    total: float
    first_update_s: float = 0.0
    steps: int = 0

    def after_first(self) -> float:
        return self.steps / (self.steps / self.total - self.first_update_s)


def ours(algo: str, steps: int, seeds: list[int], compile: str = "none", **kw: object) -> Rate:
    """Aggregate env steps/s of one batched run of ``seeds`` (compile time included)."""
    dqn = algo == "dqn"
    settings = {"env_id": "Acrobot-v1", "total_steps": steps, "checkpoint_every": 0}
    settings |= {"grad_clip": 10.0 if dqn else 0.0, "loss": "huber" if dqn else "mse", **kw}
    if compile != "none":  # a fresh compile per run: Dynamo's recompile limit is per code object
        torch._dynamo.reset()
    with tempfile.TemporaryDirectory() as d:
        dirs = [Path(d) / f"s{s}" for s in seeds]
        cfg = make_config(algo, **settings)
        trainer = Trainer(algo, cfg, dirs, seeds=seeds, progress=False, compile=compile)
        update, first = trainer.update, list[float]()

        def timed_update(batch: Batch) -> dict[str, torch.Tensor]:
            if first:
                return update(batch)
            t = time.perf_counter()
            out = update(batch)
            first.append(time.perf_counter() - t)
            return out

        trainer.update = timed_update
        return timed(len(seeds) * steps, trainer.run, first)


def timed(steps: int, run: Callable[[], object], first: list[float] | None = None) -> Rate:
    t = time.perf_counter()
    run()
    return Rate(steps / (time.perf_counter() - t), first[0] if first else 0.0, steps)


#: One measurement: the round's index (the seed of a 1-seed run) -> its rate.
Measure = Callable[[int], Rate]


def sb3_dqn(steps: int, seed: int) -> Rate:
    from stable_baselines3 import DQN

    net = {"net_arch": [64], "activation_fn": torch.nn.Tanh}
    settings: dict[str, Any] = dict(
        learning_rate=5e-4, buffer_size=50_000, learning_starts=1000, batch_size=32
    )
    settings |= dict(tau=1.0, gamma=1.0, train_freq=1, gradient_steps=1, max_grad_norm=10.0)
    settings |= dict(target_update_interval=1000, exploration_fraction=min(1.0, 100_000 / steps))
    settings |= dict(exploration_initial_eps=1.0, exploration_final_eps=0.02)
    model = DQN("MlpPolicy", "Acrobot-v1", policy_kwargs=net, seed=seed, device="cpu", **settings)
    return timed(steps, lambda: model.learn(total_timesteps=steps))


def interleaved(learners: dict[str, Measure], repeats: int) -> dict[str, list[Rate]]:
    """``repeats`` rounds of every measurement, one after another; the rates of each."""
    rates: dict[str, list[Rate]] = {name: [] for name in learners}
    for r in range(repeats):
        for name, run in learners.items():
            rates[name].append(run(r))
        print(f"round {r}: " + ", ".join(f"{n} {v[-1].total:.0f}" for n, v in rates.items()))
    return rates


def median(rates: list[Rate], of: Callable[[Rate], float] = lambda r: r.total) -> float:
    return statistics.median(map(of, rates))


def report(title: str, rates: dict[str, list[Rate]], base: str) -> None:
    """A markdown table: median rates, each run's, the ratio to ``base``, the compile time."""
    med = {k: median(v) for k, v in rates.items()}
    after = {k: median(v, Rate.after_first) for k, v in rates.items()}
    print(f"\n{title}; load average {os.getloadavg()[0]:.2f}")
    header = f"learner | env steps/s (median) | runs | ratio to {base} | first update (compile), "
    rows = [
        [k, f"{v:.0f}", ", ".join(f"{x.total:.0f}" for x in rates[k]), f"{v / med[base]:.2f}x"]
        + [f"{median(rates[k], lambda r: r.first_update_s):.1f}", f"{after[k]:.0f}"]
        + [f"{after[k] / after[base]:.2f}x"]
        for k, v in med.items()
    ]
    print("\n".join(markdown(header + "s | steps/s after it | its ratio", rows)))


def measure(
    algo: str, steps: int, seeds: list[int] | None, mode: str = "none", **kw: object
) -> Measure:
    """Our ``algo`` on ``seeds`` batched (``None``: the round's seed alone)."""
    return lambda r: ours(algo, steps, [r] if seeds is None else seeds, mode, **kw)


def modes(algo: str, args: argparse.Namespace, k: int, **kw: object) -> dict[str, Measure]:
    """One measurement of ``k`` seeds per ``--compile`` mode (1 seed: the round's seed)."""
    seeds = list(range(k)) if k > 1 else None
    name = f"ours {algo.upper()}, {k} seed{'s' * (k > 1)}, --compile "
    return {name + m: measure(algo, args.steps, seeds, m, **kw) for m in args.compile}


def acrobot(args: argparse.Namespace) -> None:
    learners: dict[str, Measure] = {"SB3 DQN": lambda r: sb3_dqn(args.steps, r)}
    for k in (1, args.seeds):
        for algo in ("dqn", "psadpg"):
            learners |= modes(algo, args, k)
    rates = interleaved(learners, args.repeats)
    report(f"Acrobot-v1, {args.steps} steps per seed, {args.repeats} rounds", rates, "SB3 DQN")
    if args.max_seeds > args.seeds:
        for algo in ("dqn", "psadpg"):
            rate = ours(algo, args.steps, list(range(args.max_seeds)), args.compile[-1]).total
            print(f"largest batch tried: {algo}, {args.max_seeds} seeds: {rate:.0f} env steps/s")


def amidar(args: argparse.Namespace) -> None:
    def env_alone(steps: int) -> None:
        env, rng = make_task_env("ALE/Amidar-v5"), np.random.default_rng(0)
        env.reset(seed=0)
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(int(rng.integers(10)))
            if term or trunc:
                env.reset()

    atari = {**atari_overrides(), "env_id": "ALE/Amidar-v5", "loss": "mse", "grad_clip": 0.0}
    n, alone = args.steps, "Amidar env alone (random actions)"
    learners: dict[str, Measure] = {alone: lambda _: timed(n, lambda: env_alone(n))}
    for stage, starts in (("acting only", 10**9), ("training", 500)):
        for algo in ("dqn", "psadpg"):
            kw = {**atari, "learning_starts": starts, "buffer_size": 10_000}
            learners[f"ours {algo.upper()}, {stage}"] = measure(algo, n, [0], **kw)
    rates = interleaved(learners, args.repeats)
    report(f"ALE/Amidar-v5, {n} agent steps per run", rates, alone)
    ratio = median(rates["ours PSADPG, training"]) / median(rates["ours DQN, training"])
    print(f"PSADPG / DQN while training: {ratio:.2f}x")


def minatar(args: argparse.Namespace) -> None:
    preset = {**minatar_overrides(), "env_id": "MinAtar/Breakout-v1", "learning_starts": 500}
    preset |= {"grad_clip": 0.0, "checkpoint_every": 0}  # MinAtar does not clip
    learners = [modes(algo, args, args.seeds, **preset) for algo in ("dqn", "psadpg")]
    rates = interleaved(learners[0] | learners[1], args.repeats)
    for algo, mine in zip(("DQN", "PSADPG"), learners, strict=True):
        title = f"MinAtar/Breakout-v1, {algo}, {args.steps} steps per seed"
        report(title, {n: rates[n] for n in mine}, next(iter(mine)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seeds", type=int, default=5, help="K for the batched runs")
    parser.add_argument("--max-seeds", type=int, default=0, help="also one run with this K")
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--atari", action="store_true", help="measure Amidar instead")
    which.add_argument("--minatar", action="store_true", help="measure MinAtar Breakout instead")
    parser.add_argument("--compile", nargs="+", choices=COMPILE_MODES, default=["none", "update"])
    args = parser.parse_args()
    torch.set_num_threads(1)
    amidar(args) if args.atari else minatar(args) if args.minatar else acrobot(args)


if __name__ == "__main__":
    main()
