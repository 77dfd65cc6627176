"""Stable-Baselines3's continuous learners on surrogate envs vs SB3's DQN on the raw env.

TD3, SAC and DDPG (SB3's replay, and ``+onehot``: ``OneHotReplayBuffer``) on each task's
surrogate env with ``continuous_preset`` (DDPG: Gaussian noise 0.1; ``--n-steps`` returns),
DQN on the raw task with RL Baselines3 Zoo's settings; each run evaluated greedily on the raw
task. The table: final return over seeds, env steps/s and its ratio to DQN's. Results:
docs/third_party.md.

    python benchmarks/third_party.py --envs CartPole-v1 --seeds 0 --steps 50000
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # `benchmarks` as a script
from stable_baselines3 import DDPG, DQN, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.noise import NormalActionNoise

import saei
from benchmarks.runner import markdown, mean_std
from saei.evaluation import run_episodes
from saei.integrations.sb3 import OneHotNStepReplayBuffer, OneHotReplayBuffer, evaluate_on_task
from saei.integrations.sb3_presets import continuous_preset

CONTINUOUS: dict[str, type[BaseAlgorithm]] = {"TD3": TD3, "SAC": SAC, "DDPG": DDPG}
LEARNERS = ("TD3", "TD3+onehot", "SAC", "SAC+onehot", "DDPG", "DDPG+onehot", "DQN")
DQN_ZOO: dict[str, Any] = dict(learning_rate=2.5e-4, batch_size=512, buffer_size=100_000)
DQN_ZOO |= dict(learning_starts=0, gamma=0.99, target_update_interval=5000, train_freq=16)
DQN_ZOO |= dict(gradient_steps=4, exploration_fraction=0.06, exploration_final_eps=0.11)


def build(learner: str, env_id: str, seed: int, n_steps: int = 1) -> BaseAlgorithm:
    """An untrained SB3 model of ``learner`` ("TD3", "SAC+onehot", "DQN", ...), the continuous
    ones with ``n_steps`` returns (SB3's own buffer's, or ``OneHotNStepReplayBuffer``)."""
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


def run(
    learner: str, env_id: str, seed: int, steps: int, episodes: int, n_steps: int = 1
) -> dict[str, Any]:
    """Train one seed; its greedy return on the raw task (episode k seeded 10000 + k)."""
    model, task = build(learner, env_id, seed, n_steps), gym.make(env_id)
    start = time.perf_counter()
    model.learn(steps)
    seconds = time.perf_counter() - start
    if isinstance(model, DQN):

        def act(obs: Any, info: dict[str, Any]) -> int:
            return int(model.predict(obs, deterministic=True)[0])

        returns = run_episodes(task, act, episodes, seed=10_000).returns
    else:
        returns = evaluate_on_task(model, task, n_episodes=episodes, sampling="greedy", seed=10_000)
    row = {"env": env_id, "learner": learner, "seed": seed, "steps": steps, "seconds": seconds}
    row |= {"n_steps": 1 if learner == "DQN" else n_steps, "steps_per_s": steps / seconds}
    return row | {"return": float(np.mean(returns))}


def table(rows: list[dict[str, Any]]) -> str:
    cells = []
    for env_id in dict.fromkeys(r["env"] for r in rows):
        group = [r for r in rows if r["env"] == env_id]
        dqn = [r["steps_per_s"] for r in group if r["learner"] == "DQN"]
        for learner in dict.fromkeys(r["learner"] for r in group):
            mine = [r for r in group if r["learner"] == learner]
            speed = float(np.mean([r["steps_per_s"] for r in mine]))
            cells.append([env_id, learner, mine[0]["n_steps"], len(mine), mine[0]["steps"]])
            cells[-1] += [mean_std([r["return"] for r in mine], 1), f"{speed:.0f}"]
            cells[-1] += [f"{speed / np.mean(dqn):.2f}" if dqn else "-"]
    header = "env | learner | n-step | seeds | steps | final greedy return | env steps/s | vs DQN"
    return "\n".join(markdown(header, cells))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--envs", nargs="+", default=["CartPole-v1", "Acrobot-v1"])
    parser.add_argument("--learners", nargs="+", default=list(LEARNERS), choices=LEARNERS)
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--steps", type=int, default=50_000)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--n-steps", type=int, default=1, help="of the continuous learners")
    parser.add_argument("--json-out", default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)

    rows = []
    for env_id, learner, seed in itertools.product(args.envs, args.learners, args.seeds):
        rows.append(run(learner, env_id, seed, args.steps, args.eval_episodes, args.n_steps))
        r = rows[-1]
        line = f"{env_id} {learner} seed {seed}: return {r['return']:.1f}, "
        print(line + f"{r['steps_per_s']:.0f} steps/s ({r['seconds']:.0f} s)", flush=True)
        if args.json_out:
            Path(args.json_out).write_text(json.dumps(rows, indent=2))
    print("\n" + table(rows))


if __name__ == "__main__":
    main()
