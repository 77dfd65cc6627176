"""Env steps/s while training: ours (DQN, PSADPG; 1 and K seeds batched) vs Stable-Baselines3 DQN.

Acrobot-v1, identical settings for every learner: a 64-unit tanh MLP, batch
32, one update per env step, learning starts at 1000, replay 50000, a hard
target update every 1000 steps, Adam lr 5e-4, Huber loss and gradient-norm
clipping at 10 for the DQNs (SB3's defaults), epsilon annealed 1.0 -> 0.02
over the first 100000 steps, CPU, one torch thread. Every learner is measured
in this one process, interleaved (``--repeats`` rounds of all of them),
summarised by the median per learner, so background load hits all alike.
For K seeds the rate is the aggregate: K x steps / wall time.

    python benchmarks/throughput.py --steps 10000 --repeats 3 --seeds 5 --max-seeds 20

Each of our learners runs once per ``--compile`` mode (default ``none update``:
eager and the one-graph update side by side). A run's rate includes its
compile time, which is reported apart too (the first update's wall time), with
the rate after it: what a run long enough to amortise the compile gets.
``--atari`` instead measures Amidar: the preprocessed env alone with random
actions, each learner before learning starts (acting only) and with updates.
``--minatar`` measures MinAtar Breakout training (its preset: 3x3x16 conv, 128
units, centered RMSProp, batch 32), K seeds batched, learning from step 500
(``--max-seeds`` applies to Acrobot only).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from agents.config import atari_overrides, make_config, minatar_overrides
from agents.envs import make_task_env
from agents.loop import COMPILE_MODES, Trainer
from agents.replay import Batch


@dataclasses.dataclass
class Rate:
    """One run: env steps/s over the whole run, and the first update's seconds (its compile)."""

    total: float
    first_update_s: float = 0.0
    steps: int = 0

    def after_first(self) -> float:
        """Env steps/s without the first update's time."""
        wall = self.steps / self.total
        return self.steps / (wall - self.first_update_s)


def ours(
    algo: str, steps: int, seeds: list[int], compile: str = "none", **overrides: object
) -> Rate:
    """Aggregate env steps/s of one batched run of ``seeds`` (compile time included)."""
    settings = {
        "env_id": "Acrobot-v1",
        "total_steps": steps,
        "checkpoint_every": 0,
        "grad_clip": 10.0 if algo == "dqn" else 0.0,
        "loss": "huber" if algo == "dqn" else "mse",
        **overrides,
    }
    cfg = make_config(algo, **settings)
    if compile != "none":  # a fresh compile per run: Dynamo's recompile limit is per code object
        torch._dynamo.reset()
    with tempfile.TemporaryDirectory() as d:
        dirs = [Path(d) / f"s{s}" for s in seeds]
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
        t = time.perf_counter()
        trainer.run()
        n = len(seeds) * steps
        return Rate(n / (time.perf_counter() - t), first[0] if first else 0.0, n)


#: One measurement: the round's index (the seed of a 1-seed run) -> its rate.
Measure = Callable[[int], Rate]


def batched(
    algo: str, steps: int, seeds: list[int], compile: str = "none", **overrides: object
) -> Measure:
    """A measurement of one batched run of ``seeds``, the same in every round."""
    return lambda _round: ours(algo, steps, seeds, compile, **overrides)


def sb3_dqn(steps: int, seed: int) -> Rate:
    from stable_baselines3 import DQN

    model = DQN(
        "MlpPolicy",
        gym.make("Acrobot-v1"),
        policy_kwargs={"net_arch": [64], "activation_fn": torch.nn.Tanh},
        learning_rate=5e-4,
        buffer_size=50_000,
        learning_starts=1000,
        batch_size=32,
        tau=1.0,
        gamma=1.0,
        train_freq=1,
        gradient_steps=1,
        target_update_interval=1000,
        exploration_fraction=min(1.0, 100_000 / steps),
        exploration_initial_eps=1.0,
        exploration_final_eps=0.02,
        max_grad_norm=10.0,
        seed=seed,
        device="cpu",
        verbose=0,
    )
    t = time.perf_counter()
    model.learn(total_timesteps=steps)
    return Rate(steps / (time.perf_counter() - t), steps=steps)


def interleaved(learners: dict[str, Measure], repeats: int) -> dict[str, list[Rate]]:
    """``repeats`` rounds of every measurement, one after another; the rates of each."""
    rates: dict[str, list[Rate]] = {name: [] for name in learners}
    for r in range(repeats):
        for name, run in learners.items():
            rates[name].append(run(r))
        done = ", ".join(f"{n} {v[-1].total:.0f}" for n, v in rates.items())
        print(f"round {r}: {done}", flush=True)
    return rates


def report(title: str, rates: dict[str, list[Rate]], base: str) -> None:
    """A markdown table: median rates, each run's, the ratio to ``base``, the compile time."""
    med = {k: statistics.median(r.total for r in v) for k, v in rates.items()}
    after = {k: statistics.median(r.after_first() for r in v) for k, v in rates.items()}
    print(f"\n{title}; load average {os.getloadavg()[0]:.2f}")
    print(
        f"| learner | env steps/s (median) | runs | ratio to {base} "
        "| first update (compile), s | steps/s after it | its ratio |"
    )
    print("|---|---|---|---|---|---|---|")
    for k, v in med.items():
        runs = ", ".join(f"{x.total:.0f}" for x in rates[k])
        first = statistics.median(r.first_update_s for r in rates[k])
        print(
            f"| {k} | {v:.0f} | {runs} | {v / med[base]:.2f}x | {first:.1f} "
            f"| {after[k]:.0f} | {after[k] / after[base]:.2f}x |"
        )


def modes(
    algo: str, name: str, args: argparse.Namespace, seeds: list[int], **kw: object
) -> dict[str, Measure]:
    """One measurement of ``seeds`` batched per ``--compile`` mode (1 seed: the round's seed)."""
    out: dict[str, Measure] = {}
    for mode in args.compile:
        label = f"ours {name}, {len(seeds)} seed{'s' if len(seeds) > 1 else ''}, --compile {mode}"
        if len(seeds) == 1:
            out[label] = lambda r, m=mode: ours(algo, args.steps, [r], m, **kw)  # type: ignore[misc]
        else:
            out[label] = batched(algo, args.steps, seeds, mode, **kw)
    return out


def acrobot(args: argparse.Namespace) -> None:
    k = list(range(args.seeds))
    learners: dict[str, Measure] = {"SB3 DQN": lambda r: sb3_dqn(args.steps, r)}
    for seeds in ([0], k):
        for algo, name in (("dqn", "DQN"), ("psadpg", "PSADPG")):
            learners.update(modes(algo, name, args, seeds))
    rates = interleaved(learners, args.repeats)
    report(f"Acrobot-v1, {args.steps} steps per seed, {args.repeats} rounds", rates, "SB3 DQN")
    if args.max_seeds > len(k):
        big = list(range(args.max_seeds))
        for algo in ("dqn", "psadpg"):
            rate = ours(algo, args.steps, big, args.compile[-1]).total
            print(f"largest batch tried: {algo}, {len(big)} seeds: {rate:.0f} env steps/s")


def amidar(args: argparse.Namespace) -> None:
    def env_alone(steps: int) -> Rate:
        env = make_task_env("ALE/Amidar-v5")
        rng = np.random.default_rng(0)
        env.reset(seed=0)
        t = time.perf_counter()
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(int(rng.integers(10)))
            if term or trunc:
                env.reset()
        return Rate(steps / (time.perf_counter() - t), steps=steps)

    atari = {**atari_overrides(), "env_id": "ALE/Amidar-v5", "loss": "mse", "grad_clip": 0.0}
    acting = {**atari, "learning_starts": 10**9, "buffer_size": 10_000}
    learning = {**atari, "learning_starts": 500, "buffer_size": 10_000}
    n = args.steps
    learners: dict[str, Measure] = {
        "Amidar env alone (random actions)": lambda _: env_alone(n),
        "ours DQN, acting only": lambda _: ours("dqn", n, [0], **acting),
        "ours PSADPG, acting only": lambda _: ours("psadpg", n, [0], **acting),
        "ours DQN, training": lambda _: ours("dqn", n, [0], **learning),
        "ours PSADPG, training": lambda _: ours("psadpg", n, [0], **learning),
    }
    rates = interleaved(learners, args.repeats)
    report(f"ALE/Amidar-v5, {n} agent steps per run", rates, "Amidar env alone (random actions)")
    med = {k: statistics.median(r.total for r in v) for k, v in rates.items()}
    ratio = med["ours PSADPG, training"] / med["ours DQN, training"]
    print(f"PSADPG / DQN while training: {ratio:.2f}x")


def minatar(args: argparse.Namespace) -> None:
    k = list(range(args.seeds))
    preset = {
        **minatar_overrides(),
        "env_id": "MinAtar/Breakout-v1",
        "learning_starts": 500,
        "grad_clip": 0.0,  # MinAtar does not clip (ours() clips DQN at 10 for Acrobot)
        "checkpoint_every": 0,
    }
    learners: dict[str, Measure] = {}
    for algo, name in (("dqn", "DQN"), ("psadpg", "PSADPG")):
        learners.update(modes(algo, name, args, k, **preset))
    rates = interleaved(learners, args.repeats)
    for name in ("DQN", "PSADPG"):
        base = next(n for n in rates if f" {name}, " in n)
        mine = {n: v for n, v in rates.items() if f" {name}, " in n}
        report(f"MinAtar/Breakout-v1, {name}, {args.steps} steps per seed", mine, base)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seeds", type=int, default=5, help="K for the batched runs")
    parser.add_argument("--max-seeds", type=int, default=0, help="also one run with this K")
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--atari", action="store_true", help="measure Amidar instead")
    which.add_argument("--minatar", action="store_true", help="measure MinAtar Breakout instead")
    parser.add_argument(
        "--compile",
        nargs="+",
        choices=COMPILE_MODES,
        default=["none", "update"],
        help="our learners' saei-train --compile modes, each run side by side",
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    amidar(args) if args.atari else minatar(args) if args.minatar else acrobot(args)


if __name__ == "__main__":
    main()
