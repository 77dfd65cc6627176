"""Per-step cost of the surrogate wrapper, as ratios measured in one process.

Per env, the median over interleaved repeats of wrapped / raw step time on one trajectory,
beside that of two raw envs (the timing's resolution); and the vector sampler's time for a
(1024, 18) batch. ``--clock cpu`` (default) times this process only, unlike wall time.

    python benchmarks/wrapper_overhead.py [--repeats 15] [--steps 20000] [--clock cpu|wall]
"""

from __future__ import annotations

import argparse
import statistics
import time
import timeit
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

import saei
from saei.sampling import ActionSampler
from saei.simplex import SimplexNormalization
from saei.spaces import ActionLayout

Clock = Callable[[], float]
CLOCKS: dict[str, Clock] = {"cpu": time.process_time, "wall": time.perf_counter}


def _time_steps(
    env: gym.Env[Any, Any], actions: list[Any], steps: int, clock: Clock
) -> tuple[float, list[Any]]:
    """Seconds per step from ``reset(seed=0)`` (unseeded resets after), and the task actions."""
    env.reset(seed=0)
    taken = []
    started = clock()
    for t in range(steps):
        _, _, terminated, truncated, info = env.step(actions[t])
        taken.append(info.get("task_action", actions[t]))
        if terminated or truncated:
            env.reset()
    return (clock() - started) / steps, taken


def step_ratio(env_id: str, steps: int, repeats: int, clock: Clock) -> tuple[float, float, float]:
    """Median raw step time, wrapped step time and their ratio (interleaved repeats); the raw
    env replays the wrapper's task actions, so both follow one trajectory (an Atari step's
    cost depends on the game state)."""
    raw = gym.make(env_id)
    wrapped = saei.SurrogateProbabilityEnv(gym.make(env_id))
    n = wrapped.layout.size
    rng = np.random.default_rng(0)
    probs = [p.astype(np.float32) for p in rng.dirichlet(np.ones(n), size=steps)]
    _, tasks = _time_steps(wrapped, probs, steps, clock)  # the sequence both envs then follow
    times = []
    for _ in range(repeats):
        r, raw_taken = _time_steps(raw, tasks, steps, clock)
        w, wrapped_taken = _time_steps(wrapped, probs, steps, clock)
        assert raw_taken == wrapped_taken == tasks, "the two runs diverged"
        times.append((r, w, w / r))
    raw_s, wrapped_s, ratio = (statistics.median(column) for column in zip(*times, strict=True))
    return raw_s, wrapped_s, ratio


def noise_floor(env_id: str, steps: int, repeats: int, clock: Clock) -> float:
    """Median step-time ratio of two identical raw envs: the timing's resolution."""
    first, second = gym.make(env_id), gym.make(env_id)
    tasks = [first.action_space.sample() for _ in range(steps)]
    ratios = [
        _time_steps(second, tasks, steps, clock)[0] / _time_steps(first, tasks, steps, clock)[0]
        for _ in range(repeats)
    ]
    return statistics.median(ratios)


def batch_sampling_time(batch: int, n: int, repeats: int, clock: Clock) -> float:
    """Median seconds for the vector sampler to validate, normalise and sample."""
    sampler = ActionSampler(ActionLayout.from_space(gym.spaces.Discrete(n)), SimplexNormalization())
    sampler.reseed(0)
    actions = np.random.default_rng(1).random((batch, n), dtype=np.float32)
    timer = timeit.Timer(lambda: sampler.draw_batch(actions), timer=clock)
    return statistics.median(timer.repeat(repeats, number=100)) / 100


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--clock", choices=sorted(CLOCKS), default="cpu")
    args = parser.parse_args()
    clock = CLOCKS[args.clock]
    envs = ["CartPole-v1"]
    try:
        import ale_py

        gym.register_envs(ale_py)
        envs.append("ALE/Amidar-v5")
    except ImportError:
        print("ale-py not installed: skipping ALE/Amidar-v5")
    print(f"times: {args.clock} clock, median of {args.repeats} interleaved repeats")
    print(f"{'env':16} {'raw us/step':>12} {'wrapped us/step':>16} {'ratio':>7}")
    for env_id in envs:
        steps = args.steps if env_id == "CartPole-v1" else max(args.steps // 10, 200)
        raw, wrapped, ratio = step_ratio(env_id, steps, args.repeats, clock)
        floor = noise_floor(env_id, steps, args.repeats, clock)
        print(
            f"{env_id:16} {raw * 1e6:12.2f} {wrapped * 1e6:16.2f} {ratio:7.3f}"
            f"   (raw vs raw: {floor:.3f})"
        )
    seconds = batch_sampling_time(1024, 18, args.repeats, clock)
    print(f"vector sampler, (1024, 18) batch: {seconds * 1e6:.1f} us (median of {args.repeats})")


if __name__ == "__main__":
    main()
