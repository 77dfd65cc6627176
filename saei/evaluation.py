"""Playing whole episodes with a fixed policy: the one evaluation loop.

:func:`run_episodes` is the loop behind ``saei.integrations.sb3.evaluate_on_task``,
``saei-eval`` and the benchmarks: episode ``k`` starts at
``env.reset(seed=seed + k)``, so each episode is reproducible on its own and
a longer evaluation extends a shorter one instead of replaying it.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable
from typing import Any, NamedTuple

import gymnasium as gym

__all__ = ["EpisodePolicy", "Episodes", "run_episodes"]

#: What :func:`run_episodes` calls: ``(obs, info) -> action``, where ``info`` is
#: the dict that came with ``obs`` (from ``reset`` or the last ``step``), so a
#: policy can read ``info["action_mask"]``.
EpisodePolicy = Callable[[Any, dict[str, Any]], Any]


class Episodes(NamedTuple):
    """The episodes :func:`run_episodes` played, in order.

    Attributes:
        returns: the undiscounted return of each episode.
        lengths: the number of steps of each episode.
        cut: how many episodes ``max_steps`` ended before the env terminated
            or truncated them itself.

    Example:
        >>> Episodes(returns=[1.0, 3.0], lengths=[1, 3], cut=1).returns
        [1.0, 3.0]
    """

    returns: list[float]
    lengths: list[int]
    cut: int


def _check_int(value: object, name: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an int, received {value!r}")
    if value < low:
        raise ValueError(f"{name} must be an int >= {low}, received {value!r}")
    return int(value)


def run_episodes(
    env: gym.Env[Any, Any],
    policy: EpisodePolicy,
    n_episodes: int,
    *,
    seed: int,
    max_steps: int | None = None,
) -> Episodes:
    """Play ``n_episodes`` episodes of ``env`` with ``policy`` and return what they scored.

    Episode ``k`` (from 0) starts at ``env.reset(seed=seed + k)`` and runs until
    the env terminates or truncates it, or until it has taken ``max_steps``
    steps (then it counts in :attr:`Episodes.cut`). The policy is called as
    ``policy(obs, info)`` with the info dict that came with ``obs``; any
    randomness of its own is the caller's to seed.

    Args:
        env: a Gymnasium env (not a vector env).
        policy: ``(obs, info) -> action``, see :data:`EpisodePolicy`.
        n_episodes: how many episodes to play, >= 1.
        seed: reset seed of the first episode, >= 0.
        max_steps: the most steps of one episode; ``None`` leaves episodes to the env.

    Returns:
        The :class:`Episodes`: returns, lengths and how many were cut.

    Raises:
        TypeError: ``n_episodes``, ``seed`` or ``max_steps`` is not an int.
        ValueError: ``n_episodes`` or ``max_steps`` is below 1, or ``seed`` below 0.

    Example:
        >>> env = gym.make("CartPole-v1")
        >>> run_episodes(env, lambda obs, info: 1, n_episodes=2, seed=0)
        Episodes(returns=[8.0, 9.0], lengths=[8, 9], cut=0)
        >>> run_episodes(env, lambda obs, info: 1, n_episodes=2, seed=0, max_steps=5)
        Episodes(returns=[5.0, 5.0], lengths=[5, 5], cut=2)
    """
    n_episodes = _check_int(n_episodes, "n_episodes", 1)
    seed = _check_int(seed, "seed", 0)
    limit = None if max_steps is None else _check_int(max_steps, "max_steps", 1)
    returns: list[float] = []
    lengths: list[int] = []
    cut = 0
    for episode in range(n_episodes):
        obs, info = env.reset(seed=seed + episode)
        total, length = 0.0, 0
        while True:
            obs, reward, terminated, truncated, info = env.step(policy(obs, info))
            total += float(reward)
            length += 1
            if terminated or truncated:
                break
            if length == limit:
                cut += 1
                break
        returns.append(total)
        lengths.append(length)
    return Episodes(returns, lengths, cut)
