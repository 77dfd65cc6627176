"""Env ids and factories: ``saei.make``, ``saei.make_vec``, ``saei/Surrogate*`` ids.

After ``import saei``, ``gymnasium.make("saei/SurrogateCartPole-v1")`` gives the
task env wrapped in :class:`saei.SurrogateProbabilityEnv` (default options).
Such an id is the task's own spec (entry point, ``max_episode_steps``, kwargs)
with the wrapper recorded as an additional wrapper, so the spec round-trips
through ``EnvSpec.to_json`` and keyword arguments of ``gymnasium.make`` go to
the task env. :func:`register_surrogate` adds ids for other envs (yours,
Atari); :func:`make` and :func:`make_vec` take wrapper options too.
"""

from __future__ import annotations

import inspect
import numbers
from typing import Any, Final, Literal, overload

import gymnasium as gym
from gymnasium.envs.registration import WrapperSpec, parse_env_id

from saei.vector import SurrogateLogitVectorEnv, SurrogateProbabilityVectorEnv
from saei.wrappers import SurrogateLogitEnv, SurrogateProbabilityEnv

__all__ = ["make", "make_vec", "register_surrogate", "surrogate_id"]

Surrogate = Literal["probability", "logit"]
_WRAPPERS: Final = {"probability": SurrogateProbabilityEnv, "logit": SurrogateLogitEnv}
_VECTOR_WRAPPERS: Final = {
    "probability": SurrogateProbabilityVectorEnv,
    "logit": SurrogateLogitVectorEnv,
}


def _keyword_options(wrapper: type) -> tuple[str, ...]:
    """The wrapper's options: the keyword-only parameters of its constructor."""
    parameters = inspect.signature(wrapper).parameters.values()
    return tuple(p.name for p in parameters if p.kind is inspect.Parameter.KEYWORD_ONLY)


#: Option names per surrogate, read from the wrappers' signatures (one source).
_OPTIONS: Final = {name: _keyword_options(wrapper) for name, wrapper in _WRAPPERS.items()}
#: Task envs that get a ``saei/Surrogate<Name>`` id on import, where installed.
DEFAULT_TASKS: Final = (
    "CartPole-v1",
    "Acrobot-v1",
    "MountainCar-v0",
    "LunarLander-v3",
    "Taxi-v3",
    "Taxi-v4",
    "FrozenLake-v1",
    "FrozenLake8x8-v1",
    "CliffWalking-v0",
    "CliffWalking-v1",
    "Blackjack-v1",
    "saei/ShortCorridor-v0",
    "saei/ParameterisedTarget-v0",
)


def _split_options(surrogate: str, kwargs: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    if surrogate not in _WRAPPERS:
        raise ValueError(f"surrogate must be one of {tuple(_WRAPPERS)}, received {surrogate!r}")
    names = _OPTIONS[surrogate]
    options = {k: v for k, v in kwargs.items() if k in names}
    return options, {k: v for k, v in kwargs.items() if k not in names}


@overload
def make(
    env_id: str, *, surrogate: Literal["probability"] = ..., **kwargs: Any
) -> SurrogateProbabilityEnv[Any]: ...
@overload
def make(env_id: str, *, surrogate: Literal["logit"], **kwargs: Any) -> SurrogateLogitEnv[Any]: ...
def make(
    env_id: str, *, surrogate: Surrogate = "probability", **kwargs: Any
) -> SurrogateProbabilityEnv[Any] | SurrogateLogitEnv[Any]:
    """``gymnasium.make(env_id)`` wrapped in a surrogate wrapper.

    Args:
        env_id: any registered id with a ``Discrete``/``MultiDiscrete`` or composite
            action space (see :mod:`saei.composite`).
        surrogate: ``"probability"`` (:class:`saei.SurrogateProbabilityEnv`) or
            ``"logit"`` (:class:`saei.SurrogateLogitEnv`).
        **kwargs: the wrapper's options (``normalization``, ``sampling``,
            ``respect_action_mask``; ``temperature``, ``bound`` for logits);
            everything else goes to ``gymnasium.make``.

    Example:
        >>> env = make("FrozenLake-v1", is_slippery=False, sampling="greedy")
        >>> env.action_space, env.unwrapped.spec.kwargs["is_slippery"]
        (Box(0.0, 1.0, (4,), float32), False)
    """
    options, env_kwargs = _split_options(surrogate, kwargs)
    wrapper: Any = _WRAPPERS[surrogate]
    return wrapper(gym.make(env_id, **env_kwargs), **options)  # type: ignore[no-any-return]


@overload
def make_vec(
    env_id: str,
    num_envs: int = 1,
    *,
    surrogate: Literal["probability"] = ...,
    vectorization_mode: str | None = None,
    vector_kwargs: dict[str, Any] | None = None,
    **kwargs: Any,
) -> SurrogateProbabilityVectorEnv: ...
@overload
def make_vec(
    env_id: str,
    num_envs: int = 1,
    *,
    surrogate: Literal["logit"],
    vectorization_mode: str | None = None,
    vector_kwargs: dict[str, Any] | None = None,
    **kwargs: Any,
) -> SurrogateLogitVectorEnv: ...
def make_vec(
    env_id: str,
    num_envs: int = 1,
    *,
    surrogate: Surrogate = "probability",
    vectorization_mode: str | None = None,
    vector_kwargs: dict[str, Any] | None = None,
    **kwargs: Any,
) -> SurrogateProbabilityVectorEnv | SurrogateLogitVectorEnv:
    """``gymnasium.make_vec(env_id, ...)`` wrapped in a vector surrogate wrapper.

    Sampling is batched over all sub-envs (one NumPy pass per step).

    Args:
        env_id: a registered id with a ``Discrete``/``MultiDiscrete`` or composite
            action space.
        num_envs: number of sub-envs, an int >= 1 (``TypeError``, ``ValueError``).
        surrogate: ``"probability"`` or ``"logit"``.
        vectorization_mode: as in ``gymnasium.make_vec`` (``"sync"``, ``"async"``,
            ``"vector_entry_point"``).
        vector_kwargs: as in ``gymnasium.make_vec``.
        **kwargs: the wrapper's options; everything else goes to the task env.

    Example:
        >>> envs = make_vec("CartPole-v1", num_envs=4)
        >>> envs.single_action_space, envs.action_space.shape
        (Box(0.0, 1.0, (2,), float32), (4, 2))
        >>> envs.close()
    """
    count = _env_count(num_envs)
    options, env_kwargs = _split_options(surrogate, kwargs)
    envs = gym.make_vec(
        env_id,
        num_envs=count,
        vectorization_mode=vectorization_mode,
        vector_kwargs=vector_kwargs,
        **env_kwargs,
    )
    wrapper: Any = _VECTOR_WRAPPERS[surrogate]
    return wrapper(envs, **options)  # type: ignore[no-any-return]


def _env_count(num_envs: object) -> int:
    """``num_envs`` as an int >= 1 (NumPy integers too), else ``TypeError``/``ValueError``."""
    if isinstance(num_envs, bool) or not isinstance(num_envs, numbers.Integral):
        raise TypeError(f"num_envs must be an int, received {num_envs!r}")
    if num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, received {num_envs!r}")
    return int(num_envs)


def surrogate_id(env_id: str) -> str:
    """The ``saei/Surrogate<Name>-v<N>`` id of a task env id.

    Example:
        >>> surrogate_id("ALE/Amidar-v5"), surrogate_id("CartPole-v1")
        ('saei/SurrogateAmidar-v5', 'saei/SurrogateCartPole-v1')
    """
    _, name, version = parse_env_id(env_id)
    return f"saei/Surrogate{name}" + ("" if version is None else f"-v{version}")


def register_surrogate(env_id: str, *, surrogate: Surrogate = "probability", **options: Any) -> str:
    """Registers the surrogate id of ``env_id`` with ``gymnasium``.

    The new spec is ``env_id``'s own plus the surrogate wrapper (with
    ``options``) as an additional wrapper. It has no vector entry point, so
    ``gymnasium.make_vec`` wraps each sub-env; :func:`make_vec` samples in one
    batch instead. Registration goes through ``gymnasium.register``, so
    Gymnasium's checks and warnings apply (re-registering an id warns
    "Overriding environment ... already in registry").

    Args:
        env_id: a registered task id (for Atari, ``import ale_py`` first).
        surrogate: ``"probability"`` or ``"logit"``.
        **options: the wrapper's options.

    Returns:
        The new id, see :func:`surrogate_id`.

    Example:
        >>> register_surrogate("FrozenLake8x8-v1", normalization="project")
        'saei/SurrogateFrozenLake8x8-v1'
        >>> gym.make("saei/SurrogateFrozenLake8x8-v1").spec.additional_wrappers[-1].kwargs
        {'normalization': 'project', 'sampling': 'sample', 'respect_action_mask': True}
        >>> import warnings
        >>> with warnings.catch_warnings(record=True) as caught:
        ...     warnings.simplefilter("always")
        ...     _ = register_surrogate("FrozenLake8x8-v1")  # back to the defaults
        >>> "Overriding environment saei/SurrogateFrozenLake8x8-v1" in str(caught[0].message)
        True
    """
    options_known, extra = _split_options(surrogate, options)
    if extra:
        raise TypeError(
            f"unknown {surrogate} wrapper options {sorted(extra)}; expected some of "
            f"{_OPTIONS[surrogate]}"
        )
    task = gym.spec(env_id)
    wrapper = _WRAPPERS[surrogate]
    new_id = surrogate_id(env_id)
    gym.register(
        id=new_id,
        entry_point=task.entry_point,
        reward_threshold=task.reward_threshold,
        nondeterministic=task.nondeterministic,
        max_episode_steps=task.max_episode_steps,
        order_enforce=task.order_enforce,
        disable_env_checker=task.disable_env_checker,
        kwargs=dict(task.kwargs),
        additional_wrappers=(
            *task.additional_wrappers,
            WrapperSpec(wrapper.__name__, f"saei.wrappers:{wrapper.__name__}", options_known),
        ),
    )
    return new_id


def register_envs() -> None:
    """Registers saei's own envs and the surrogate ids of :data:`DEFAULT_TASKS`.

    Runs on ``import saei``; ids already registered (a second call, or ids you
    registered yourself) are left as they are.
    """
    if "saei/ShortCorridor-v0" not in gym.registry:
        gym.register(
            id="saei/ShortCorridor-v0",
            entry_point="saei.envs.short_corridor:ShortCorridorEnv",
            max_episode_steps=1000,
            kwargs={"max_episode_steps": None},  # the TimeLimit wrapper alone truncates
        )
    if "saei/ParameterisedTarget-v0" not in gym.registry:
        gym.register(
            id="saei/ParameterisedTarget-v0",
            entry_point="saei.envs.parameterised:ParameterisedTargetEnv",
        )
    for task in DEFAULT_TASKS:
        if task in gym.registry and surrogate_id(task) not in gym.registry:
            register_surrogate(task)
