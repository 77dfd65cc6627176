"""Env steps/s while training on Acrobot-v1: ours (DQN, PSADPG) vs Stable-Baselines3 DQN.

Identical settings for all three: a 64-unit tanh MLP, batch 32, one update per
env step, learning starts at 1000, replay 50000, a hard target update every
1000 steps, Adam lr 5e-4, Huber loss and gradient-norm clipping at 10 for the
DQNs (SB3's defaults), epsilon annealed 1.0 -> 0.02 over the first 100000
steps, CPU, one torch thread. All measured in this one process, interleaved
(``--repeats`` rounds of SB3, ours DQN, ours PSADPG) and summarised by the
median per learner, so background load hits all of them alike. Prints the
ratios to SB3.

    python benchmarks/throughput.py --steps 20000 --repeats 3
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import torch

from agents.config import make_config
from agents.loop import Trainer


def ours(algo: str, steps: int, seed: int) -> float:
    cfg = make_config(
        algo,
        env_id="Acrobot-v1",
        total_steps=steps,
        seed=seed,
        checkpoint_every=0,
        grad_clip=10.0 if algo == "dqn" else 0.0,
        loss="huber" if algo == "dqn" else "mse",
    )
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        Trainer(algo, cfg, Path(d) / "run", progress=False).run()
        return steps / (time.perf_counter() - t)


def sb3_dqn(steps: int, seed: int) -> float:
    from stable_baselines3 import DQN

    env = gym.make("Acrobot-v1")
    model = DQN(
        "MlpPolicy",
        env,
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
    return steps / (time.perf_counter() - t)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)
    rates: dict[str, list[float]] = {"sb3 DQN": [], "ours DQN": [], "ours PSADPG": []}
    for r in range(args.repeats):
        rates["sb3 DQN"].append(sb3_dqn(args.steps, r))
        rates["ours DQN"].append(ours("dqn", args.steps, r))
        rates["ours PSADPG"].append(ours("psadpg", args.steps, r))
        print(f"round {r}: " + ", ".join(f"{k} {v[-1]:.0f}" for k, v in rates.items()), flush=True)
    med = {k: statistics.median(v) for k, v in rates.items()}
    base = med["sb3 DQN"]
    print(f"\nAcrobot-v1, {args.steps} steps per run, {args.repeats} rounds, median env steps/s")
    print(f"(load average before/after: see os.getloadavg = {os.getloadavg()})")
    print("| learner | env steps/s (median) | runs | ratio to SB3 DQN |")
    print("|---|---|---|---|")
    for k, v in med.items():
        runs = ", ".join(f"{x:.0f}" for x in rates[k])
        print(f"| {k} | {v:.0f} | {runs} | {v / base:.2f}x |")


if __name__ == "__main__":
    main()
