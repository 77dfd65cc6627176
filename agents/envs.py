"""Environments: look-up with clear errors, the task env, and one env per seed.

:func:`make_task_env` checks the id before building anything (so a typo fails
before a run directory is touched), then uses Gymnasium's own wrappers.
:func:`make_seed_envs` builds what the training loop steps: a ``SyncVectorEnv``
with one sub-env per seed, each with its own surrogate wrapper rather than one
``saei`` vector wrapper around all, so each seed samples the stream it would have alone.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, SyncVectorEnv


class EnvSpecError(ValueError):
    """The environment id is unknown or cannot be built."""


class ActionSpaceError(TypeError):
    """The environment's actions are not ``Discrete``."""


class ObservationSpaceError(TypeError):
    """The environment's observations are not a space the networks take (``Box``, ``Discrete``)."""


def is_minatar(env_id: str) -> bool:
    """Whether ``env_id`` names a MinAtar game, from the id alone (before ``minatar`` is imported).

    Example:
        >>> is_minatar("MinAtar/Breakout-v1"), is_minatar("ALE/Breakout-v5")
        (True, False)
    """
    return env_id.startswith("MinAtar/")


@contextlib.contextmanager
def sigint_deferred() -> Iterator[None]:
    """Hold back a Ctrl-C (SIGINT) that arrives in the body, then deliver it once the body is done.

    For code that would swallow the ``KeyboardInterrupt``: ``minatar.gym``
    imports seaborn inside a bare ``except:``. Outside the main thread, where
    no handler can be set, the body just runs.

    Example:
        >>> import os
        >>> try:
        ...     with sigint_deferred():
        ...         try:
        ...             os.kill(os.getpid(), signal.SIGINT)
        ...         except BaseException:  # swallowed, as a bare except would
        ...             pass
        ... except KeyboardInterrupt:
        ...     print("delivered after the body")
        delivered after the body
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.SIG_DFL if previous is None else previous)
    if caught:
        signal.raise_signal(signal.SIGINT)


def register_minatar() -> None:
    """Register MinAtar's Gymnasium ids, which Gymnasium 1.x does not load from its entry point.

    Raises:
        EnvSpecError: the ``minatar`` package is not installed.
    """
    try:
        with sigint_deferred():
            import minatar.gym  # type: ignore[import-untyped]
    except ImportError:
        raise EnvSpecError(
            "MinAtar environments need the minatar package: "
            'pip install -e ".[minatar]" (or pip install "minatar>=1.0.15")'
        ) from None
    if "MinAtar/Breakout-v1" not in gym.registry:
        minatar.gym.register_envs()


class ChannelFirst(
    gym.ObservationWrapper[np.ndarray, Any, np.ndarray], gym.utils.RecordConstructorArgs
):
    """Channel-last ``(H, W, C)`` grids as channel-first ``(C, H, W)`` bool arrays.

    MinAtar's 0/1 grids are bool or uint8 depending on its version; bool output
    keeps one byte per cell in replay, and the encoder does not take them for
    0..255 pixels. A class rather than a ``TransformObservation`` with a lambda,
    so the env pickles into checkpoints.

    Example:
        >>> import pickle
        >>> env = ChannelFirst(make_task_env("MinAtar/Breakout-v1").env)
        >>> env.observation_space
        Box(False, True, (4, 10, 10), bool)
        >>> obs, _ = env.reset(seed=0)
        >>> obs.shape, obs.dtype, type(pickle.loads(pickle.dumps(env))).__name__
        ((4, 10, 10), dtype('bool'), 'ChannelFirst')
    """

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        space = env.observation_space
        if not (isinstance(space, gym.spaces.Box) and len(space.shape) == 3):
            raise TypeError(f"ChannelFirst needs a 3-D Box observation space, got {space}")
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.ObservationWrapper.__init__(self, env)
        h, w, c = space.shape
        self.observation_space = gym.spaces.Box(0, 1, (c, h, w), np.bool_)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        out: np.ndarray = np.ascontiguousarray(np.moveaxis(observation, -1, 0), dtype=np.bool_)
        return out


def _spec(env_id: str) -> gym.envs.registration.EnvSpec:
    if is_minatar(env_id):
        register_minatar()
    with contextlib.suppress(gym.error.Error):
        return gym.spec(env_id)
    with contextlib.suppress(ImportError):
        import ale_py

        gym.register_envs(ale_py)
    with contextlib.suppress(ImportError):
        import saei  # noqa: F401  (registers saei/... ids)
    try:
        return gym.spec(env_id)
    except gym.error.Error as exc:
        raise EnvSpecError(f"unknown environment id {env_id!r}: {exc}") from None


def is_atari(env_id: str) -> bool:
    """Whether ``env_id`` is an ALE (Atari) environment.

    Example:
        >>> is_atari("ALE/Amidar-v5"), is_atari("Amidar-v0"), is_atari("Acrobot-v1")
        (True, True, False)
    """
    entry = _spec(env_id).entry_point
    return isinstance(entry, str) and entry.startswith("ale_py")


def make_task_env(env_id: str, **kwargs: Any) -> gym.Env[Any, Any]:
    """Build the task env ``env_id`` (``gymnasium.make(env_id, **kwargs)``) ready for the learners.

    Atari ids get Gymnasium's ``AtariPreprocessing`` (84x84 grayscale, frame
    skip 4, up to 30 no-op starts) and a 4-frame stack; MinAtar ids are made
    channel-first bool (:class:`ChannelFirst`); ``Discrete`` observations are
    one-hot encoded as float32.

    Raises:
        EnvSpecError: unknown id, or one whose package is not installed.
        ActionSpaceError: the action space is not ``Discrete``.
        ObservationSpaceError: the observations are neither ``Box`` nor ``Discrete``.

    Example:
        >>> make_task_env("Acrobot-v1").action_space
        Discrete(3)
        >>> make_task_env("Pendulum-v1")
        Traceback (most recent call last):
        ...
        agents.envs.ActionSpaceError: Pendulum-v1 has action space Box(-2.0, 2.0, (1,), float32); \
the agents need a Discrete action space
    """
    atari = is_atari(env_id)
    if atari:
        kwargs = {"obs_type": "grayscale", "frameskip": 1, **kwargs}
    try:
        env = gym.make(env_id, **kwargs)
    except gym.error.Error as exc:
        raise EnvSpecError(f"cannot build environment {env_id!r}: {exc}") from None
    except ImportError as exc:  # the entry point's module (or one it imports) is not installed
        raise EnvSpecError(
            f"cannot build environment {env_id!r}: {exc} (is its package installed?)"
        ) from None
    if not isinstance(env.action_space, gym.spaces.Discrete):
        env.close()
        raise ActionSpaceError(
            f"{env_id} has action space {env.action_space}; the agents need a Discrete action space"
        )
    if atari:
        env = gym.wrappers.AtariPreprocessing(env, noop_max=30, frame_skip=4, screen_size=84)
        env = gym.wrappers.FrameStackObservation(env, 4)
    elif is_minatar(env_id):
        env = ChannelFirst(env)
    elif isinstance(env.observation_space, gym.spaces.Discrete):
        env = gym.wrappers.DtypeObservation(gym.wrappers.FlattenObservation(env), np.float32)
    if not isinstance(env.observation_space, gym.spaces.Box):
        env.close()
        raise ObservationSpaceError(
            f"{env_id} has observation space {env.observation_space}; "
            "the agents need a Box or Discrete one"
        )
    return env


def vectorize(envs: Sequence[gym.Env[Any, Any]]) -> SyncVectorEnv:
    """One ``SyncVectorEnv`` (``SAME_STEP`` autoreset) over already built sub-envs.

    Example:
        >>> v = vectorize([gym.make("CartPole-v1") for _ in range(2)])
        >>> v.num_envs, v.metadata["autoreset_mode"].name
        (2, 'SAME_STEP')
    """
    fns = [lambda env=env: env for env in envs]
    return SyncVectorEnv(fns, autoreset_mode=AutoresetMode.SAME_STEP)


def make_seed_envs(
    env_id: str,
    n: int,
    wrap: Callable[[gym.Env[Any, Any]], gym.Env[Any, Any]],
    clip_rewards: bool = False,
) -> SyncVectorEnv:
    """``n`` training envs, one per seed: task env, episode statistics, reward clipping, ``wrap``.

    The statistics are the true scores; with ``clip_rewards`` only the learner sees clipped ones.

    Example:
        >>> envs = make_seed_envs("Acrobot-v1", 3, lambda e: e, clip_rewards=True)
        >>> envs.reset(seed=[0, 1, 2])[0].shape, type(envs.envs[0]).__name__
        ((3, 6), 'ClipReward')
    """

    def make() -> gym.Env[Any, Any]:
        env: gym.Env[Any, Any] = gym.wrappers.RecordEpisodeStatistics(make_task_env(env_id))
        return wrap(gym.wrappers.ClipReward(env, -1.0, 1.0) if clip_rewards else env)

    return vectorize([make() for _ in range(n)])


def step_info(infos: dict[str, Any], key: str) -> np.ndarray:
    """``infos[key]`` of the step just taken, for every sub-env of a ``SAME_STEP`` vector env.

    Sub-envs that finished report their step's info in ``infos["final_info"]``
    (``infos`` itself then holds their reset info).

    Example:
        >>> infos = {"k": np.array([1, 0]), "_k": np.array([True, False]),
        ...          "final_info": {"k": np.array([0, 7]), "_k": np.array([False, True])}}
        >>> step_info(infos, "k").tolist()
        [1, 7]
    """
    final = infos.get("final_info", {})
    source = infos if key in infos else final
    out = np.array(source[key], copy=True)
    if source is infos and key in final:
        done = final["_" + key]
        out[done] = final[key][done]
    return out


__all__ = ["ActionSpaceError", "ChannelFirst", "EnvSpecError", "ObservationSpaceError", "is_atari"]
__all__ += ["is_minatar", "make_seed_envs", "make_task_env", "register_minatar", "sigint_deferred"]
__all__ += ["step_info", "vectorize"]
