"""Task environments: look-up with clear errors, Atari preprocessing, one-hot obs.

:func:`make_task_env` is what the CLI calls. It checks the id before building
anything (so a typo fails before a run directory is touched), imports
``ale_py`` for Atari ids, applies the standard Atari preprocessing (84x84
grayscale, frame skip 4 with max-pooling of the last two frames, up to 30
no-op starts, a 4-frame stack; reward clipping is done by the learner, so the
env reports true scores) and refuses envs whose actions are not ``Discrete``.

The preprocessing is implemented here in NumPy (an exact area-average resize)
rather than with Gymnasium's ``AtariPreprocessing``, which needs OpenCV.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np


class EnvSpecError(ValueError):
    """The environment id is unknown or cannot be built."""


class ActionSpaceError(TypeError):
    """The environment's actions are not ``Discrete``."""


def _area_matrix(n_in: int, n_out: int) -> np.ndarray:
    """(n_out, n_in) matrix averaging input cells over each output cell (area resize)."""
    scale = n_in / n_out
    m = np.zeros((n_out, n_in), dtype=np.float64)
    for j in range(n_out):
        lo, hi = j * scale, (j + 1) * scale
        for i in range(int(np.floor(lo)), int(np.ceil(hi))):
            overlap = min(hi, i + 1) - max(lo, i)
            if overlap > 0:
                m[j, i] = overlap / scale
    return m.astype(np.float32)


def area_resize(frame: np.ndarray, size: int = 84) -> np.ndarray:
    """Resize a 2-D uint8 frame to ``size`` x ``size`` by area averaging.

    Example:
        >>> img = np.full((210, 160), 100, np.uint8)
        >>> out = area_resize(img)
        >>> out.shape, out.dtype, int(out.min()), int(out.max())
        ((84, 84), dtype('uint8'), 100, 100)
    """
    h, w = frame.shape
    ry = _area_matrix(h, size)
    rx = _area_matrix(w, size).T
    out = ry @ frame.astype(np.float32) @ rx
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


class AtariPreprocessing(gym.Wrapper[np.ndarray, int, np.ndarray, int]):
    """Frame skip with max-pooling, no-op starts and an 84x84 grayscale frame.

    Expects an ALE env built with ``obs_type="grayscale"`` and ``frameskip=1``.

    Example:
        >>> import ale_py
        >>> gym.register_envs(ale_py)
        >>> env = AtariPreprocessing(gym.make("ALE/Amidar-v5", obs_type="grayscale", frameskip=1))
        >>> env.reset(seed=0)[0].shape
        (84, 84)

    Args:
        env: the ALE env.
        frame_skip: frames per agent step (rewards summed).
        noop_max: at most this many no-op actions after each reset.
        size: output height and width.
    """

    def __init__(
        self, env: gym.Env[Any, Any], frame_skip: int = 4, noop_max: int = 30, size: int = 84
    ) -> None:
        super().__init__(env)
        shape = env.observation_space.shape
        if shape is None or len(shape) != 2:
            raise ValueError(f"expected 2-D grayscale frames, got observation shape {shape}")
        self.frame_skip = frame_skip
        self.noop_max = noop_max
        self._ry = _area_matrix(shape[0], size)
        self._rx = np.ascontiguousarray(_area_matrix(shape[1], size).T)
        self.observation_space = gym.spaces.Box(0, 255, (size, size), np.uint8)

    def _frame(self, raw: np.ndarray) -> np.ndarray:
        out = self._ry @ raw.astype(np.float32) @ self._rx
        out += 0.5
        return out.astype(np.uint8)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        noops = (
            int(self.env.unwrapped.np_random.integers(1, self.noop_max + 1)) if self.noop_max else 0
        )
        for _ in range(noops):
            obs, _, terminated, truncated, info = self.env.step(0)
            if terminated or truncated:
                obs, info = self.env.reset()
        return self._frame(obs), info

    def step(self, action: int) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        total = 0.0
        terminated = truncated = False
        info: dict[str, Any] = {}
        prev = None
        obs = None
        for k in range(self.frame_skip):
            obs, reward, terminated, truncated, info = self.env.step(action)
            total += float(reward)
            if terminated or truncated:
                break
            if k == self.frame_skip - 2:
                prev = obs.copy()
        frame = obs if prev is None else np.maximum(prev, obs)
        return self._frame(frame), total, terminated, truncated, info


class OneHotObservation(gym.ObservationWrapper[np.ndarray, Any, Any]):
    """Encode a ``Discrete`` observation as a float32 one-hot vector.

    Example:
        >>> env = OneHotObservation(gym.make("FrozenLake-v1"))
        >>> obs, _ = env.reset(seed=0)
        >>> obs.shape, float(obs.sum())
        ((16,), 1.0)
    """

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        super().__init__(env)
        space = env.observation_space
        if not isinstance(space, gym.spaces.Discrete):
            raise TypeError(f"expected a Discrete observation space, got {space}")
        self._n = int(space.n)
        self._start = int(space.start)
        self._eye = np.eye(self._n, dtype=np.float32)
        self.observation_space = gym.spaces.Box(0.0, 1.0, (self._n,), np.float32)

    def observation(self, observation: Any) -> np.ndarray:
        return self._eye[int(observation) - self._start]


def _spec(env_id: str) -> gym.envs.registration.EnvSpec:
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

    Atari ids get :class:`AtariPreprocessing` and a 4-frame stack (observations
    uint8 (4, 84, 84)); ``Discrete`` observations are one-hot encoded.

    Args:
        env_id: a Gymnasium id.
        **kwargs: passed to ``gymnasium.make``.

    Raises:
        EnvSpecError: unknown id (a ``ValueError``).
        ActionSpaceError: the action space is not ``Discrete`` (a ``TypeError``).

    Example:
        >>> make_task_env("Acrobot-v1").action_space
        Discrete(3)
        >>> make_task_env("Pendulum-v1")
        Traceback (most recent call last):
        ...
        agents.envs.ActionSpaceError: Pendulum-v1 has action space Box(-2.0, 2.0, (1,), float32); \
the agents need a Discrete action space
    """
    spec = _spec(env_id)
    atari = isinstance(spec.entry_point, str) and spec.entry_point.startswith("ale_py")
    if atari:
        kwargs = {"obs_type": "grayscale", "frameskip": 1, **kwargs}
    try:
        env = gym.make(env_id, **kwargs)
    except gym.error.Error as exc:
        raise EnvSpecError(f"cannot build environment {env_id!r}: {exc}") from None
    if not isinstance(env.action_space, gym.spaces.Discrete):
        space = env.action_space
        env.close()
        raise ActionSpaceError(
            f"{env_id} has action space {space}; the agents need a Discrete action space"
        )
    if atari:
        env = gym.wrappers.FrameStackObservation(AtariPreprocessing(env), 4)
    elif isinstance(env.observation_space, gym.spaces.Discrete):
        env = OneHotObservation(env)
    if not isinstance(env.observation_space, gym.spaces.Box):
        space = env.observation_space
        env.close()
        raise TypeError(f"{env_id} has observation space {space}; expected Box or Discrete")
    return env


__all__ = [
    "ActionSpaceError",
    "AtariPreprocessing",
    "EnvSpecError",
    "OneHotObservation",
    "area_resize",
    "is_atari",
    "make_task_env",
]
