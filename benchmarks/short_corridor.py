"""PSADPG (n-step) vs DQN on ``saei/ShortCorridor-v0`` (Sutton & Barto, Example 13.1).

The corridor's states are aliased (one observation), so the best memoryless
policy is stochastic: P(right) = 2 - sqrt(2), value -11.657. A greedy learner
such as DQN can at best go right deterministically, which never reaches the
goal; with its epsilon = 0.1 exploration that is P(right) = 0.95, value -44.2.

For each variant and seed this trains with constant epsilon 0.1 and reports
the learned P(right) of the policy itself (PSADPG: the actor's p, without the
exploration noise; DQN: its greedy action), its exact value J(p), and the
exact value of the behaviour policy with the exploration noise.

    python benchmarks/short_corridor.py --steps 50000 100000 --seeds 0 1 2 3 4
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import torch

from agents.checkpoint import load_checkpoint
from agents.config import make_config
from agents.loop import Trainer
from saei.envs.short_corridor import OPTIMAL_P_RIGHT, OPTIMAL_VALUE, short_corridor_value

EPS = 0.1
SLOW = 5e-6  # actor learning rate that lets p settle (see PSADPGConfig.actor_lr)
#: Every variant's settings: the corridor, constant epsilon, a checkpoint at the end only.
CORRIDOR = dict(
    env_id="saei/ShortCorridor-v0", eps_start=EPS, eps_end=EPS, eps_steps=0, checkpoint_every=0
)
TUNED = {"buffer_size": 2000, "batch_size": 128, "actor_lr": SLOW}
VARIANTS: dict[str, tuple[str, dict[str, object]]] = {
    "PSADPG Monte-Carlo (n_step 1000), replay 2000, batch 128, actor lr 5e-6": (
        "psadpg",
        {"n_step": 1000, **TUNED},
    ),
    "PSADPG 1-step, replay 2000, batch 128, actor lr 5e-6": ("psadpg", {"n_step": 1, **TUNED}),
    "PSADPG Monte-Carlo, replay 50000, batch 128, actor lr 5e-6": (
        "psadpg",
        {**TUNED, "n_step": 1000, "buffer_size": 50_000},
    ),
    "PSADPG Monte-Carlo, replay 2000, batch 128, paper lr 5e-4": (
        "psadpg",
        {**TUNED, "n_step": 1000, "actor_lr": 0.0},
    ),
    "PSADPG 1-step, paper settings (replay 50000, batch 32, lr 5e-4)": ("psadpg", {}),
    "DQN 1-step": ("dqn", {}),
    "DQN Monte-Carlo, replay 2000, batch 128": (
        "dqn",
        {"n_step": 1000, "buffer_size": 2000, "batch_size": 128},
    ),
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
    parser.add_argument("--variants", nargs="*", type=int, default=list(range(len(VARIANTS))),
                        help="indices into VARIANTS")  # fmt: skip
    parser.add_argument("--critic", default="expected", help="PSADPG critic")
    args = parser.parse_args()
    rows = []
    names = list(VARIANTS)
    for steps in args.steps:
        for index in args.variants:
            name = names[index]
            algo, kw = VARIANTS[name]
            if algo == "psadpg":
                kw = {"critic": args.critic, **kw}
            ps, js, jbs = [], [], []
            for seed in args.seeds:
                tag = f"v{index}_{steps}_seed{seed}"
                out = args.out / tag
                cfg = make_config(algo, **CORRIDOR, total_steps=steps, seed=seed, **kw)
                t = time.time()
                if (out / "checkpoint.pt").exists():
                    trainer = Trainer(algo, None, out, resume=True, progress=False)
                else:
                    trainer = Trainer(algo, cfg, out, progress=False)
                trainer.run()
                assert load_checkpoint(out / "checkpoint.pt")["loop"]["step"] == steps
                p = p_right(trainer)
                behaviour = (1 - EPS) * p + EPS / 2
                ps.append(p)
                js.append(short_corridor_value(p))
                jbs.append(short_corridor_value(behaviour))
                print(
                    f"{name}, {steps} steps, seed {seed}: p(right) {p:.4f}, J(p) {fmt(js[-1])}, "
                    f"J(behaviour) {fmt(jbs[-1])} ({time.time() - t:.0f}s)",
                    flush=True,
                )
            rows.append((f"{name}, {steps} steps", ps, js, jbs))
    print(
        f"\nsaei/ShortCorridor-v0, epsilon {EPS}, PSADPG critic {args.critic}, "
        f"seeds {args.seeds}; "
        f"optimum p(right) = {OPTIMAL_P_RIGHT:.4f}, J = {OPTIMAL_VALUE:.3f}\n"
    )
    print("| variant | p(right) per seed | J(p) per seed | J(p) within 5% of optimum "
          "| J of the behaviour policy (eps 0.1) per seed |")  # fmt: skip
    print("|---|---|---|---|---|")
    for name, ps, js, jbs in rows:
        ok = sum(j >= OPTIMAL_VALUE * 1.05 for j in js)
        print(
            f"| {name} | {', '.join(f'{p:.3f}' for p in ps)} | {', '.join(fmt(j) for j in js)} "
            f"| {ok}/{len(js)} | {', '.join(fmt(j) for j in jbs)} |"
        )


if __name__ == "__main__":
    main()
