"""Environments: look-up with clear errors, the task env, and one env per seed.

:func:`make_task_env` checks the id before building anything (so a typo fails
before a run directory is touched); beyond that it uses Gymnasium's own
wrappers. MinAtar ids register themselves on first use (Gymnasium 1.x does not
load the package's entry point).

:func:`make_seed_envs` builds what the training loop steps: a ``SyncVectorEnv``
(``SAME_STEP`` autoreset) with one sub-env per seed. One surrogate wrapper per
seed rather than one ``saei`` vector wrapper around all of them, because each
seed needs its own sampling stream to be the stream it would have alone.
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
    """Whether ``env_id`` names a MinAtar game (``MinAtar/Breakout-v1``, ...).

    Decided from the id alone, so it works before ``minatar`` is imported.

    Example:
        >>> is_minatar("MinAtar/Breakout-v1"), is_minatar("ALE/Breakout-v5")
        (True, False)
    """
    return env_id.startswith("MinAtar/")


@contextlib.contextmanager
def sigint_deferred() -> Iterator[None]:
    """Hold back a Ctrl-C (SIGINT) that arrives in the body, then deliver it once the body is done.

    For code that would swallow the ``KeyboardInterrupt``: ``minatar.gym``
    imports seaborn inside a bare ``except:``, so a Ctrl-C during that (slow)
    import was lost and the run trained on. Whatever handler was in place
    receives the held-back signal (by default: ``KeyboardInterrupt`` here).
    Outside the main thread, where no handler can be set, the body just runs.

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
    """Register MinAtar's Gymnasium ids (``MinAtar/<Game>-v0`` and ``-v1``).

    A Ctrl-C during the import interrupts it (:func:`sigint_deferred`).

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

    MinAtar's observations are ``(10, 10, C)`` 0/1 grids (bool in minatar
    1.0.15, uint8 in later versions); the conv encoders take ``(C, H, W)``.
    The output is bool whatever the input, so replay keeps one byte per cell
    and the encoder does not mistake 0/1 uint8 cells for 0..255 pixels. A
    class, not a ``TransformObservation`` with a lambda, so the env pickles
    (checkpoints save it).

    Args:
        env: an env with a 3-D ``Box`` observation space.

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
    try:
        return gym.spec(env_id)
    except gym.error.Error:
        pass
    try:
        import ale_py

        gym.register_envs(ale_py)
    except ImportError:
        pass
    try:
        import saei  # noqa: F401  (registers saei/... ids when available)
    except ImportError:
        pass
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
    """Build the task env ``env_id`` ready for the learners.

    Atari ids get Gymnasium's ``AtariPreprocessing`` (84x84 grayscale, frame
    skip 4, up to 30 no-op starts) and a 4-frame stack; MinAtar ids are made
    channel-first bool (:class:`ChannelFirst`); ``Discrete`` observations are
    one-hot encoded as float32.

    Args:
        env_id: a Gymnasium id.
        **kwargs: passed to ``gymnasium.make``.

    Raises:
        EnvSpecError: (a ``ValueError``) unknown id, or one that cannot be
            built here, e.g. because the module of its entry point is not installed.
        ActionSpaceError: (a ``TypeError``) the action space is not ``Discrete``.
        ObservationSpaceError: (a ``TypeError``) the observations are neither
            ``Box`` nor ``Discrete`` (a ``Tuple``, a ``Dict``, ...).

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
        space = env.action_space
        env.close()
        raise ActionSpaceError(
            f"{env_id} has action space {space}; the agents need a Discrete action space"
        )
    if atari:
        env = gym.wrappers.AtariPreprocessing(env, noop_max=30, frame_skip=4, screen_size=84)
        env = gym.wrappers.FrameStackObservation(env, 4)
    elif is_minatar(env_id):
        env = ChannelFirst(env)
    elif isinstance(env.observation_space, gym.spaces.Discrete):
        env = gym.wrappers.DtypeObservation(gym.wrappers.FlattenObservation(env), np.float32)
    if not isinstance(env.observation_space, gym.spaces.Box):
        space = env.observation_space
        env.close()
        raise ObservationSpaceError(
            f"{env_id} has observation space {space}; the agents need a Box or Discrete one"
        )
    return env


def make_seed_env(
    env_id: str, wrap: Callable[[gym.Env[Any, Any]], gym.Env[Any, Any]], clip_rewards: bool
) -> gym.Env[Any, Any]:
    """One seed's training env: task env -> episode statistics -> reward clipping -> ``wrap``.

    The statistics are the true scores; with ``clip_rewards`` only the learner sees clipped ones.

    Example:
        >>> env = make_seed_env("CartPole-v1", lambda e: e, clip_rewards=True)
        >>> [type(w).__name__ for w in (env, env.env)]
        ['ClipReward', 'RecordEpisodeStatistics']
    """
    env: gym.Env[Any, Any] = gym.wrappers.RecordEpisodeStatistics(make_task_env(env_id))
    if clip_rewards:
        env = gym.wrappers.ClipReward(env, -1.0, 1.0)
    return wrap(env)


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
    """``n`` training envs (:func:`make_seed_env`), one per seed, as one vector env.

    Example:
        >>> envs = make_seed_envs("Acrobot-v1", 3, lambda e: e)
        >>> envs.reset(seed=[0, 1, 2])[0].shape
        (3, 6)
    """
    return vectorize([make_seed_env(env_id, wrap, clip_rewards) for _ in range(n)])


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


__all__ = [
    "ActionSpaceError",
    "ChannelFirst",
    "EnvSpecError",
    "ObservationSpaceError",
    "is_atari",
    "is_minatar",
    "make_seed_env",
    "make_seed_envs",
    "make_task_env",
    "register_minatar",
    "sigint_deferred",
    "step_info",
    "vectorize",
]
