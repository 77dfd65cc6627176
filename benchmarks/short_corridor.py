"""PSADPG (n-step) vs DQN on ``saei/ShortCorridor-v0`` (Sutton & Barto, Example 13.1).

The corridor's states are aliased, so the best memoryless policy is stochastic (P(right) =
2 - sqrt(2), value -11.657); DQN's best, right always, is worth -44.2 at epsilon 0.1. Per
variant and seed, with constant epsilon 0.1: the policy's own P(right) (PSADPG: the actor's
p; DQN: its greedy action), its exact value J(p), and that of the behaviour policy.

    python benchmarks/short_corridor.py --steps 50000 100000 --seeds 0 1 2 3 4
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # `benchmarks` as a script

from agents.config import make_config
from agents.loop import Trainer
from benchmarks.runner import markdown
from saei.envs.short_corridor import OPTIMAL_P_RIGHT, OPTIMAL_VALUE, short_corridor_value

EPS = 0.1
SLOW = 5e-6  # actor learning rate that lets p settle (see PSADPGConfig.actor_lr)
#: Every variant's settings: the corridor, constant epsilon, a checkpoint at the end only.
CORRIDOR = dict(
    env_id="saei/ShortCorridor-v0", eps_start=EPS, eps_end=EPS, eps_steps=0, checkpoint_every=0
)
SMALL: dict[str, object] = {"buffer_size": 2000, "batch_size": 128}
TUNED = {**SMALL, "actor_lr": SLOW}
MC = {**TUNED, "n_step": 1000}
VARIANTS: dict[str, tuple[str, dict[str, object]]] = {
    "PSADPG Monte-Carlo (n_step 1000), replay 2000, batch 128, actor lr 5e-6": ("psadpg", MC),
    "PSADPG 1-step, replay 2000, batch 128, actor lr 5e-6": ("psadpg", {**TUNED, "n_step": 1}),
    "PSADPG Monte-Carlo, replay 50000, batch 128, actor lr 5e-6": (
        "psadpg",
        {**MC, "buffer_size": 50_000},
    ),
    "PSADPG Monte-Carlo, replay 2000, batch 128, paper lr 5e-4": (
        "psadpg",
        {**MC, "actor_lr": 0.0},
    ),
    "PSADPG 1-step, paper settings (replay 50000, batch 32, lr 5e-4)": ("psadpg", {}),
    "DQN 1-step": ("dqn", {}),
    "DQN Monte-Carlo, replay 2000, batch 128": ("dqn", {**SMALL, "n_step": 1000}),
}


def p_right(trainer: Trainer) -> float:
    """P(right) of the learned policy itself (no exploration)."""
    obs = torch.ones(1, 1, 1)  # (seed, batch, obs): the corridor's one observation, one-hot
    agent = trainer.agent
    if trainer.algo == "psadpg":
        return float(agent.probs(obs)[0, 0, 1])  # type: ignore[attr-defined]
    return float(agent.greedy(obs)[0, 0] == 1)  # type: ignore[attr-defined]


def fmt(x: float) -> str:
    return "-inf" if math.isinf(x) else f"{x:.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, nargs="+", default=[50_000])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--out", type=Path, default=Path("runs/short_corridor"))
    every = list(range(len(VARIANTS)))
    parser.add_argument("--variants", nargs="*", type=int, default=every, help="into VARIANTS")
    parser.add_argument("--critic", default="expected", help="PSADPG critic")
    args = parser.parse_args()
    rows = []
    for steps, index in itertools.product(args.steps, args.variants):
        name, (algo, kw) = list(VARIANTS.items())[index]
        kw = {"critic": args.critic, **kw} if algo == "psadpg" else kw
        ps, js, jbs = [], [], []
        for seed in args.seeds:
            out, t = args.out / f"v{index}_{steps}_seed{seed}", time.time()
            if (out / "checkpoint.pt").exists():
                trainer = Trainer(algo, None, out, resume=True, progress=False)
            else:
                cfg = make_config(algo, **CORRIDOR, total_steps=steps, seed=seed, **kw)
                trainer = Trainer(algo, cfg, out, progress=False)
            trainer.run()
            ps.append(p_right(trainer))
            js.append(short_corridor_value(ps[-1]))
            jbs.append(short_corridor_value((1 - EPS) * ps[-1] + EPS / 2))
            line = f"{name}, {steps} steps, seed {seed}: p(right) {ps[-1]:.4f}, J(p) {fmt(js[-1])}"
            print(f"{line}, J(behaviour) {fmt(jbs[-1])} ({time.time() - t:.0f}s)", flush=True)
        ok = f"{sum(j >= OPTIMAL_VALUE * 1.05 for j in js)}/{len(js)}"
        rows.append([f"{name}, {steps} steps", ", ".join(f"{p:.3f}" for p in ps)])
        rows[-1] += [", ".join(map(fmt, js)), ok, ", ".join(map(fmt, jbs))]
    head = f"\nsaei/ShortCorridor-v0, epsilon {EPS}, PSADPG critic {args.critic}, seeds "
    print(
        f"{head}{args.seeds}; optimum p(right) = {OPTIMAL_P_RIGHT:.4f}, J = {OPTIMAL_VALUE:.3f}\n"
    )
    header = "variant | p(right) per seed | J(p) per seed | J(p) within 5% of optimum | "
    print("\n".join(markdown(header + "J of the behaviour policy (eps 0.1) per seed", rows)))


if __name__ == "__main__":
    main()
