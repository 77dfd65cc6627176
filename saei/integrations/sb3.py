"""Stable-Baselines3 on the surrogate interface: one-hot replay and deployment.

SB3's DDPG, TD3 and SAC accept ``Box`` actions only; on a surrogate env
(:class:`saei.SurrogateProbabilityEnv`, :class:`saei.SurrogateLogitEnv`) they
control a ``Discrete`` or ``MultiDiscrete`` task unchanged. This module adds
the two pieces a user needs around them:

* :class:`OneHotReplayBuffer` (and :class:`OneHotNStepReplayBuffer` for
  n-step returns, :class:`OneHotDictReplayBuffer` for ``Dict`` observations),
  for ``replay_buffer_class=``: the buffer stores the one-hot
  vector of the action the env actually sampled (``info["task_action"]``)
  instead of the agent's probability vector, the storage choice of PSADPG.
* :func:`deploy` and :func:`evaluate_on_task`: a trained model as a
  :class:`saei.TaskPolicy` acting on the original discrete env.
* :class:`SimplexTD3Policy`, :class:`SimplexSACPolicy`,
  :class:`SimplexFloorNoise` and :class:`SimplexEntropyTarget`: policies made
  for the simplex, with a critic exact for the interface, and their
  exploration (:mod:`saei.integrations.sb3_simplex`).

The buffers live in :mod:`saei.integrations.sb3_replay`, the policies in
:mod:`saei.integrations.sb3_simplex`; this module, the integration's one
import, hands them on with the deployment functions.

Needs the ``sb3`` extra (``pip install saei[sb3]``); ``import saei`` never
imports this module.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm

from saei.evaluation import run_episodes
from saei.integrations.sb3_replay import (
    OneHotDictReplayBuffer,
    OneHotNStepReplayBuffer,
    OneHotReplayBuffer,
    scaled_corners,
    scaled_one_hot,
)
from saei.integrations.sb3_simplex import (
    SimplexCritic,
    SimplexEntropyTarget,
    SimplexFloorNoise,
    SimplexSACPolicy,
    SimplexTD3Policy,
)
from saei.policy import TaskPolicy, resolve_sampling
from saei.sampling import Sampling

__all__ = [
    "OneHotDictReplayBuffer",
    "OneHotNStepReplayBuffer",
    "OneHotReplayBuffer",
    "SimplexCritic",
    "SimplexEntropyTarget",
    "SimplexFloorNoise",
    "SimplexSACPolicy",
    "SimplexTD3Policy",
    "deploy",
    "evaluate_on_task",
    "scaled_corners",
    "scaled_one_hot",
]


def _training_env(model: BaseAlgorithm) -> gym.Env[Any, Any] | None:
    """The first sub-env of ``model``'s own env, where SB3 keeps it in this process."""
    venv = model.get_env()
    if venv is None:
        return None
    envs = getattr(venv.unwrapped, "envs", None)  # DummyVecEnv
    return envs[0] if envs else None


def deploy(
    model: BaseAlgorithm,
    env: gym.Env[Any, Any] | None = None,
    sampling: Sampling = "greedy",
    seed: int | None = None,
    *,
    mode: Sampling | None = None,
) -> TaskPolicy:
    """A trained SB3 model as a policy of the original discrete env.

    The result is ``saei.TaskPolicy(model, sampling, seed, env=env)``: it calls
    ``model.predict(obs, deterministic=True)`` for the probability vector (or
    logits) and takes the most likely task action (``sampling="greedy"``) or
    samples one (``sampling="sample"``, the stochastic policy ``phi . mu``).
    The default is ``"greedy"``, as SB3's ``evaluate_policy`` is deterministic
    by default; ``TaskPolicy`` itself defaults to ``"sample"`` (the theorem's
    policy). Observation normalisation of a ``VecNormalize`` env is not applied.

    Args:
        model: an SB3 model trained on a surrogate env.
        env: the surrogate env the model was trained on (its normalisation or
            softmax and its action blocks are used). Default: the model's own
            env when it is a ``DummyVecEnv``; otherwise a ``Discrete(n)`` task
            with ``"sum"`` normalisation (pass ``env`` for a loaded model trained
            on logits or on a ``MultiDiscrete`` task).
        sampling: ``"greedy"`` or ``"sample"`` (the wrappers' and
            ``TaskPolicy``'s name for the choice).
        seed: seeds the policy's sampling (``sampling="sample"``).
        mode: deprecated spelling of ``sampling`` (a ``DeprecationWarning``).

    Example:
        >>> import saei
        >>> from stable_baselines3 import TD3
        >>> model = TD3("MlpPolicy", saei.make("CartPole-v1"), policy_kwargs={"net_arch": [8]})
        >>> policy = deploy(model, sampling="greedy")
        >>> task_env = gym.make("CartPole-v1")
        >>> obs, _ = task_env.reset(seed=0)
        >>> policy(obs) in (0, 1)
        True
    """
    sampling = resolve_sampling(sampling, mode, "deploy")
    if not isinstance(model.action_space, spaces.Box):
        raise TypeError(
            f"deploy needs a model trained on a surrogate env (a Box action space), "
            f"received one with {model.action_space!r}"
        )
    return TaskPolicy(model, sampling, seed, env=env if env is not None else _training_env(model))


def evaluate_on_task(
    model: BaseAlgorithm | TaskPolicy,
    task_env: gym.Env[Any, Any],
    n_episodes: int = 10,
    sampling: Sampling = "greedy",
    seed: int = 0,
    env: gym.Env[Any, Any] | None = None,
    *,
    mode: Sampling | None = None,
) -> list[float]:
    """Episode returns of a trained model deployed on the raw task env.

    Episode ``k`` starts from ``task_env.reset(seed=seed + k)``; the policy's
    sampling is seeded with ``seed``, so the evaluation is reproducible. An
    ``info["action_mask"]`` of the task env is passed to the policy. The loop
    is :func:`saei.evaluation.run_episodes`.

    Args:
        model: an SB3 model trained on a surrogate env, or a :class:`saei.TaskPolicy`.
        task_env: the original env (``Discrete`` or ``MultiDiscrete`` actions).
        n_episodes: number of episodes, an int >= 1.
        sampling: ``"greedy"`` (the default, as in :func:`deploy`) or
            ``"sample"``; ignored for a ``TaskPolicy``, which has its own.
        seed: seed of the first episode and of the policy's sampling.
        env: the surrogate env the model was trained on, see :func:`deploy`.
        mode: deprecated spelling of ``sampling`` (a ``DeprecationWarning``).

    Returns:
        The undiscounted return of each episode.

    Raises:
        TypeError: ``n_episodes`` or ``seed`` is not an int.
        ValueError: ``n_episodes`` is below 1 or ``seed`` below 0.

    Example:
        >>> import numpy as np
        >>> import saei
        >>> policy = saei.TaskPolicy(lambda obs: np.array([0.0, 1.0]), sampling="greedy")
        >>> evaluate_on_task(policy, gym.make("CartPole-v1"), n_episodes=2)
        [8.0, 9.0]
    """
    sampling = resolve_sampling(sampling, mode, "evaluate_on_task")
    if isinstance(model, TaskPolicy):
        policy = model
        policy.reseed(seed)
    else:
        policy = deploy(model, env, sampling, seed)
    return run_episodes(
        task_env, lambda obs, info: policy(obs, info.get("action_mask")), n_episodes, seed=seed
    ).returns
