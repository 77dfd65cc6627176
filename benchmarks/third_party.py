"""Stable-Baselines3's continuous learners on surrogate envs vs SB3's DQN on the raw env.

TD3, SAC and DDPG (each with SB3's default replay and with
``saei.integrations.sb3.OneHotReplayBuffer``) train on the surrogate env of
each task; SB3's DQN trains on the raw task with the same step budget. Each
run is then evaluated greedily on the *raw* task (10 episodes; surrogate
learners deployed with ``saei.integrations.sb3.evaluate_on_task``). One table:
final return (mean +/- std over seeds) and training env steps/s, with the
speed as a ratio to DQN's measured in the same process. The continuous learners
can use n-step returns (``--n-steps``; with 1-step returns none of them left
-500 on Acrobot-v1 within 30k steps here).

Settings. Continuous learners: 64x64 networks, batch 128, buffer 100k,
100 warm-up steps, 4 gradient steps every 4 env steps, learning rate 1e-3
(those of tests/test_sb3_learning.py); DDPG adds Gaussian action noise 0.1.
DQN: RL Baselines3 Zoo's ``hyperparams/dqn.yml`` entries for CartPole-v1 and
Acrobot-v1 (lr 2.5e-4, batch 512, buffer 100k, target update 5000, train_freq
16, 4 gradient steps, exploration fraction 0.06 to eps 0.11), default network.

Results (seed 0): docs/third_party.md.

    python benchmarks/third_party.py                        # 3 seeds x 50k steps: hours on 2 cores
    python benchmarks/third_party.py --steps 5000 --seeds 0 --envs CartPole-v1
    python benchmarks/third_party.py --learners TD3 SAC DQN --json-out runs/third_party.json
    python benchmarks/third_party.py --envs Acrobot-v1 --n-steps 5  # 5-step returns
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import DDPG, DQN, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.noise import NormalActionNoise

import saei
from saei.evaluation import run_episodes
from saei.integrations.sb3 import OneHotNStepReplayBuffer, OneHotReplayBuffer, evaluate_on_task
from saei.integrations.sb3_presets import continuous_preset

CONTINUOUS: dict[str, type[BaseAlgorithm]] = {"TD3": TD3, "SAC": SAC, "DDPG": DDPG}
LEARNERS = ("TD3", "TD3+onehot", "SAC", "SAC+onehot", "DDPG", "DDPG+onehot", "DQN")
DQN_ZOO: dict[str, Any] = {
    "learning_rate": 2.5e-4,
    "batch_size": 512,
    "buffer_size": 100_000,
    "learning_starts": 0,
    "gamma": 0.99,
    "target_update_interval": 5000,
    "train_freq": 16,
    "gradient_steps": 4,
    "exploration_fraction": 0.06,
    "exploration_final_eps": 0.11,
}


def build(learner: str, env_id: str, seed: int, n_steps: int = 1) -> BaseAlgorithm:
    """An untrained SB3 model of ``learner`` ("TD3", "SAC+onehot", "DQN", ...).

    ``n_steps > 1`` gives the continuous learners n-step returns (SB3's own
    buffer, or :class:`OneHotNStepReplayBuffer`); DQN keeps the zoo's settings.
    """
    if learner == "DQN":
        return DQN("MlpPolicy", gym.make(env_id), seed=seed, device="cpu", **DQN_ZOO)
    name, _, buffer = learner.partition("+")
    env = saei.make(env_id)
    n = env.layout.size
    extra: dict[str, Any] = {}
    if name == "DDPG":
        extra["action_noise"] = NormalActionNoise(np.zeros(n), np.full(n, 0.1))
    if buffer == "onehot" and n_steps > 1:
        extra["replay_buffer_class"] = OneHotNStepReplayBuffer
        extra["replay_buffer_kwargs"] = {"n_steps": n_steps, "gamma": 0.99}
    elif buffer == "onehot":
        extra["replay_buffer_class"] = OneHotReplayBuffer
    else:
        extra["n_steps"] = n_steps
    return CONTINUOUS[name]("MlpPolicy", env, **continuous_preset(seed=seed, **extra))


def raw_returns(model: BaseAlgorithm, env_id: str, episodes: int) -> list[float]:
    """Greedy returns on the raw task; episode k is seeded 10_000 + k."""
    task = gym.make(env_id)
    if isinstance(model, DQN):

        def act(obs: Any, info: dict[str, Any]) -> int:
            return int(model.predict(obs, deterministic=True)[0])

        return run_episodes(task, act, episodes, seed=10_000).returns
    return evaluate_on_task(model, task, n_episodes=episodes, sampling="greedy", seed=10_000)


def run(
    learner: str, env_id: str, seed: int, steps: int, episodes: int, n_steps: int = 1
) -> dict[str, Any]:
    model = build(learner, env_id, seed, n_steps)
    start = time.perf_counter()
    model.learn(steps)
    seconds = time.perf_counter() - start
    returns = raw_returns(model, env_id, episodes)
    return {
        "env": env_id,
        "learner": learner,
        "seed": seed,
        "steps": steps,
        "n_steps": 1 if learner == "DQN" else n_steps,
        "seconds": seconds,
        "steps_per_s": steps / seconds,
        "return": float(np.mean(returns)),
    }


def table(rows: list[dict[str, Any]]) -> str:
    lines = [
        "| env | learner | n-step | seeds | steps | final greedy return | env steps/s | vs DQN |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for env_id in dict.fromkeys(r["env"] for r in rows):
        group = [r for r in rows if r["env"] == env_id]
        dqn = [r["steps_per_s"] for r in group if r["learner"] == "DQN"]
        for learner in dict.fromkeys(r["learner"] for r in group):
            mine = [r for r in group if r["learner"] == learner]
            ret = np.array([r["return"] for r in mine])
            speed = float(np.mean([r["steps_per_s"] for r in mine]))
            ratio = f"{speed / np.mean(dqn):.2f}" if dqn else "-"
            first = mine[0]
            lines.append(
                f"| {env_id} | {learner} | {first['n_steps']} | {len(mine)} | {first['steps']} | "
                f"{ret.mean():.1f} +/- {ret.std():.1f} | {speed:.0f} | {ratio} |"
            )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--envs", nargs="+", default=["CartPole-v1", "Acrobot-v1"])
    parser.add_argument("--learners", nargs="+", default=list(LEARNERS), choices=LEARNERS)
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--steps", type=int, default=50_000)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument(
        "--n-steps", type=int, default=1, help="n-step returns of the continuous learners"
    )
    parser.add_argument("--json-out", default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)

    rows = []
    for env_id in args.envs:
        for learner in args.learners:
            for seed in args.seeds:
                row = run(learner, env_id, seed, args.steps, args.eval_episodes, args.n_steps)
                rows.append(row)
                print(
                    f"{env_id} {learner} seed {seed}: return {row['return']:.1f}, "
                    f"{row['steps_per_s']:.0f} steps/s ({row['seconds']:.0f} s)",
                    flush=True,
                )
                if args.json_out:
                    with open(args.json_out, "w") as f:
                        json.dump(rows, f, indent=2)
    print()
    print(table(rows))


if __name__ == "__main__":
    main()
