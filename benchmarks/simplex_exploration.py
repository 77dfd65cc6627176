"""SB3 TD3 + SimplexTD3Policy on CartPole-v1: which exploration, measured over seeds.

``none`` (the env's categorical draw only, as DA-AC), ``floor`` (``SimplexFloorNoise``, eps
1 -> 0.05 over the first half), ``entropy`` (``ent_coef`` 0.05), ``floor+entropy`` and
``floor+auto`` (``ent_coef`` learned from 0.05 toward 0.6 log 2 nats by
``SimplexEntropyTarget``), with ``OneHotReplayBuffer`` and ``continuous_preset``; greedy
returns on the raw env, kept per variant, seed and steps in ``--out`` so that a rerun trains
only what is missing.

    python benchmarks/simplex_exploration.py --seeds 0 1 2 --steps 10000
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

import saei
from saei.integrations.sb3 import OneHotReplayBuffer, evaluate_on_task
from saei.integrations.sb3_presets import continuous_preset
from saei.integrations.sb3_simplex import (
    SimplexEntropyTarget,
    SimplexFloorNoise,
    SimplexTD3Policy,
)

VARIANTS = ("none", "floor", "entropy", "floor+entropy", "floor+auto")


def train(variant: str, seed: int, steps: int) -> dict[str, Any]:
    """Train one seed of ``variant``; its greedy returns on the raw env and the wall time."""
    from stable_baselines3 import TD3

    env, t0 = saei.make("CartPole-v1"), time.perf_counter()
    floor = "floor" in variant
    noise = SimplexFloorNoise(env.action_space, 1.0, 0.05, steps // 2) if floor else None
    replay = {"replay_buffer_class": OneHotReplayBuffer}
    settings = continuous_preset(seed=seed, learning_starts=1000, action_noise=noise, **replay)
    auto = {"ent_coef": "auto_0.05", "target_entropy_ratio": 0.6}
    entropy = auto if "auto" in variant else {"ent_coef": 0.05 if "entropy" in variant else 0.0}
    settings["policy_kwargs"] |= entropy
    callback = SimplexEntropyTarget() if "auto" in variant else None
    model = TD3(SimplexTD3Policy, env, **settings).learn(steps, callback=callback)
    returns = evaluate_on_task(model, gym.make("CartPole-v1"), n_episodes=10, seed=10_000)
    return {"greedy": float(np.mean(returns)), "seconds": time.perf_counter() - t0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variants", nargs="+", choices=VARIANTS, default=list(VARIANTS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--out", type=Path, default=Path("runs/simplex_exploration.json"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    results: dict[str, Any] = json.loads(args.out.read_text()) if args.out.is_file() else {}
    for variant in args.variants:
        for seed in args.seeds:
            key = f"{variant}/{seed}/{args.steps}"
            if key not in results:
                results[key] = train(variant, seed, args.steps)
                args.out.parent.mkdir(parents=True, exist_ok=True)
                args.out.write_text(json.dumps(results, indent=1) + "\n")
            print(key, results[key], flush=True)
    for variant in args.variants:
        scores = [results[f"{variant}/{s}/{args.steps}"]["greedy"] for s in args.seeds]
        print(f"{variant:>14}: greedy per seed {scores}, median {np.median(scores):.1f}")


if __name__ == "__main__":
    main()
