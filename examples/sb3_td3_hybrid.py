"""Stable-Baselines3's TD3, unchanged, learns a hybrid (parameterised) action task.

``saei/ParameterisedTarget-v0`` asks each step for ``(choice, aims)`` in
``Tuple(Discrete(3), Box(-1, 1, (3,)))``: which of three targets to take and
where to aim (see ``saei.envs.parameterised``; the optimal return is exactly
``10 * 17/32 = 5.3125``, a random policy earns about -5). TD3 accepts one
``Box``; ``saei.make(..., surrogate="logit")`` gives it one: three logits for
the choice, then the aims with their own bounds. The env samples the choice
from the softmax and passes the aims through; the trained model is deployed on
the *raw* env. With ``--one-hot`` the replay buffer stores the one-hot of the
sampled choice (and the aims as taken) instead of the logits.

Contexts do not depend on the actions (a contextual bandit), so ``gamma=0`` is
the exact discount for this task's optimum. Settings as in
``tests/test_sb3_composite.py``.

    python examples/sb3_td3_hybrid.py                    # 8k steps, 35 s here: 95%
    python examples/sb3_td3_hybrid.py --total-steps 300  # a smoke run
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import TD3
from stable_baselines3.common.noise import NormalActionNoise

import saei
from saei.envs import OPTIMAL_STEP_REWARD
from saei.integrations.sb3 import OneHotReplayBuffer, evaluate_on_task
from saei.integrations.sb3_presets import continuous_preset

ENV_ID = "saei/ParameterisedTarget-v0"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--total-steps", type=int, default=8_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--one-hot", action="store_true", help="store one-hots of the choice")
    args = parser.parse_args()
    torch.set_num_threads(1)

    env = saei.make(ENV_ID, surrogate="logit", bound=3.0)
    print("TD3 acts in", env.action_space, "; the task gets", env.env.action_space)
    print("layout:", [(leaf.path, leaf.start, leaf.stop) for leaf in env.layout.leaves])
    size = env.layout.size
    replay = {
        "replay_buffer_class": OneHotReplayBuffer,
        "replay_buffer_kwargs": {"task_action_space": env.env.action_space},
    }
    kwargs = continuous_preset(  # the shared networks and batch, one gradient step per step
        learning_rate=3e-4,
        gamma=0.0,
        learning_starts=min(500, args.total_steps // 2),
        train_freq=1,
        gradient_steps=1,
        action_noise=NormalActionNoise(np.zeros(size), np.full(size, 0.1)),
        seed=args.seed,
        **(replay if args.one_hot else {}),
    )
    model = TD3("MlpPolicy", env, **kwargs)
    start = time.perf_counter()
    model.learn(args.total_steps, progress_bar=True)
    seconds = time.perf_counter() - start
    print(
        f"trained {args.total_steps} steps in {seconds:.0f} s "
        f"({args.total_steps / seconds:.0f} steps/s)"
    )

    returns = evaluate_on_task(model, gym.make(ENV_ID), n_episodes=args.eval_episodes, env=env)
    optimum = 10 * OPTIMAL_STEP_REWARD
    print(
        f"greedy return on the raw {ENV_ID} over {args.eval_episodes} episodes: "
        f"{np.mean(returns):.1f} +/- {np.std(returns):.1f} "
        f"({np.mean(returns) / optimum:.0%} of the optimum {optimum:.4f}; random play: -5)"
    )


if __name__ == "__main__":
    main()
