"""RLlib's PPO with continuous (Box) actions on a surrogate env, with remote env runners.

The scale-out path: ``ray.tune.register_env`` registers a factory for
``saei.SurrogateProbabilityEnv(gym.make(task))``; PPO's policy is a Gaussian
over the probability-vector action (a ``Box``), and sampling happens in
separate env-runner processes. The same script runs on a laptop (a local Ray
instance) and on a cluster (``--address``).

Needs ``ray[rllib]``, which pins its own Gymnasium: run it in its own virtual
environment (``bash scripts/rllib_venv.sh`` makes ``.venv-rllib``)::

    .venv-rllib/bin/python examples/rllib_surrogate.py --iterations 5
    .venv-rllib/bin/python examples/rllib_surrogate.py --address auto --env-runners 16

Each iteration prints the episodes the remote runners sampled and their mean
return; ``--json-out`` writes the same figures (and the runners' process ids)
to a file.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from typing import Any

ENV_NAME = "saei-surrogate"


def _episode_counter() -> Any:
    import gymnasium as gym

    class EpisodeCounter(gym.Wrapper):
        """Counts the episodes finished in this process (read back from the runners)."""

        def __init__(self, env: Any) -> None:
            super().__init__(env)
            self.episodes_done = 0

        def step(self, action: Any) -> Any:
            result = self.env.step(action)
            self.episodes_done += bool(result[2] or result[3])
            return result

    return EpisodeCounter


def make_surrogate_env(env_config: Any) -> Any:
    """The env factory registered with Ray: a surrogate of ``env_config["task"]``.

    Ray calls it inside each env-runner process with an ``EnvContext`` (a dict
    with ``worker_index``); imports happen there, so the runner processes need
    only ``saei`` and Gymnasium installed.
    """
    import gymnasium as gym

    import saei

    env = saei.SurrogateProbabilityEnv(gym.make(env_config.get("task", "CartPole-v1")))
    return _episode_counter()(env)


def runner_report(runner: Any) -> tuple[int, int, int]:
    """(runner index, process id, episodes its envs finished), run inside a runner."""
    envs = runner.env.unwrapped.envs
    done = sum(int(env.get_wrapper_attr("episodes_done")) for env in envs)
    return runner.worker_index, os.getpid(), done


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--task", default="CartPole-v1", help="a Discrete-action Gymnasium id")
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--env-runners", type=int, default=2)
    parser.add_argument("--address", default=None, help="a Ray cluster address (or 'auto')")
    parser.add_argument("--num-cpus", type=int, default=None, help="CPUs of a local Ray instance")
    parser.add_argument("--batch", type=int, default=2000, help="env steps per iteration")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json-out", default=None, help="write per-iteration figures here")
    args = parser.parse_args()

    import ray
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.tune.registry import register_env

    if args.address is None:
        ray.init(num_cpus=args.num_cpus, include_dashboard=False)
    else:
        ray.init(address=args.address)
    algo = None
    try:
        register_env(ENV_NAME, make_surrogate_env)
        config = (
            PPOConfig()
            .environment(ENV_NAME, env_config={"task": args.task})
            .env_runners(
                num_env_runners=args.env_runners,
                num_envs_per_env_runner=1,
                num_cpus_per_env_runner=1,
                rollout_fragment_length="auto",
            )
            .learners(num_learners=0)
            .training(
                train_batch_size_per_learner=args.batch,
                minibatch_size=min(256, args.batch),
                num_epochs=4,
                lr=3e-4,
            )
            .debugging(seed=args.seed)
        )
        if args.address is None and args.num_cpus is not None:
            # the driver (with its learner) needs no CPU of its own beyond the runners'
            config = config.resources(num_cpus_for_main_process=0)
        build = getattr(config, "build_algo", None) or config.build
        algo = build()
        group = algo.env_runner_group
        runners = group.foreach_env_runner(runner_report, local_env_runner=False)
        print(f"{len(runners)} remote env runners (index, pid, episodes): {sorted(runners)}")
        space = make_surrogate_env({"task": args.task}).action_space
        print(f"PPO acts in {space}, the surrogate action space of {args.task}")
        history = []
        for iteration in range(1, args.iterations + 1):
            start = time.perf_counter()
            result = algo.train()
            runner_results = result["env_runners"]
            row = {
                "iteration": iteration,
                "episodes": int(runner_results.get("num_episodes", 0)),
                "env_steps": int(runner_results.get("num_env_steps_sampled", 0)),
                "episode_return_mean": float(
                    runner_results.get("episode_return_mean", float("nan"))
                ),
                "seconds": time.perf_counter() - start,
            }
            history.append(row)
            print(
                f"iteration {iteration}: {row['episodes']} episodes, {row['env_steps']} env steps "
                f"sampled by the remote runners, mean return {row['episode_return_mean']:.1f} "
                f"({row['seconds']:.1f} s)"
            )
        runners = group.foreach_env_runner(runner_report, local_env_runner=False)
        print(f"episodes finished per remote runner (index, pid, episodes): {sorted(runners)}")
        if args.json_out:
            with open(args.json_out, "w") as f:
                json.dump(
                    {
                        "driver_pid": os.getpid(),
                        "remote_runners": sorted(runners),
                        "healthy_remote_runners": group.num_healthy_remote_workers(),
                        "history": history,
                    },
                    f,
                    indent=2,
                )
    finally:
        if algo is not None:
            algo.stop()
        ray.shutdown()
        print("ray shut down", flush=True)


if __name__ == "__main__":
    main()
