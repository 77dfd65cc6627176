"""Deploying a surrogate policy on the task env: ``pi = phi . mu``.

A learner trained on a surrogate env is a deterministic map ``mu`` from
observations to probability vectors (or logits). :class:`TaskPolicy` composes
it with the sampling step ``phi`` (or the greedy argmax, the theorem's
deterministic case), giving a policy that acts on the original env directly.
"""

from __future__ import annotations

import numbers
import warnings
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from saei.composite import CompositeSampler, surrogate_sampler
from saei.sampling import SAMPLINGS, ActionSampler, Sampling
from saei.simplex import SimplexNormalization, as_finite_array, validated
from saei.wrappers import sampler_of

__all__ = ["TaskPolicy", "resolve_sampling"]


def resolve_sampling(sampling: Any, mode: Any, owner: str) -> Sampling:
    """The ``sampling`` choice, from the deprecated ``mode=`` spelling where given.

    ``sampling=`` is the one name of the sample/greedy choice everywhere (the
    wrappers, :class:`TaskPolicy`, ``saei.integrations.sb3.deploy`` and
    ``evaluate_on_task``); ``mode=`` still works, with a ``DeprecationWarning``.

    Raises:
        ValueError: the choice is not ``"sample"`` or ``"greedy"``.
    """
    if mode is not None:
        warnings.warn(
            f"{owner}(mode=...) is deprecated, use sampling={mode!r} instead",
            DeprecationWarning,
            stacklevel=3,
        )
        sampling = mode
    if sampling not in SAMPLINGS:
        raise ValueError(f"sampling must be one of {SAMPLINGS}, received {sampling!r}")
    result: Sampling = sampling
    return result


def _check_seed(seed: object) -> int | None:
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
        raise TypeError(f"seed must be an int or None, received {seed!r}")
    if seed < 0:
        raise ValueError(f"seed must be an int >= 0 or None, received {seed!r}")
    return int(seed)


class TaskPolicy:
    """An obs -> task-action policy from an obs -> probability-vector policy.

    Args:
        surrogate_policy: a callable ``obs -> action`` of the surrogate env, or
            an object with a Stable-Baselines3 style
            ``predict(obs, deterministic=True) -> (action, state)``.
        sampling: ``"sample"`` (the default) draws the task action from the
            probabilities (the stochastic policy ``phi . mu`` of the theorem);
            ``"greedy"`` takes the most likely. The same name and values as the
            wrappers' ``sampling=``.
        seed: seed of the policy's own sampling generator, an int >= 0 or
            ``None`` (fresh entropy).
        env: the surrogate env the policy was trained on (its normalisation or
            softmax and its action blocks are used), or the task env (its
            ``Discrete``/``MultiDiscrete`` or composite space, ``"sum"``
            normalisation).
            Default: ``Discrete(n)`` with ``n`` the length of the policy's output.
        mode: deprecated spelling of ``sampling`` (a ``DeprecationWarning``).

    Raises:
        TypeError: ``surrogate_policy`` is neither callable nor has ``predict``;
            ``seed`` is not an int.
        ValueError: ``sampling`` is not ``"sample"`` or ``"greedy"``; ``seed`` is negative.

    Example:
        >>> import gymnasium as gym
        >>> import numpy as np
        >>> policy = TaskPolicy(lambda obs: np.array([0.1, 0.9]), sampling="greedy")
        >>> env = gym.make("CartPole-v1")
        >>> obs, _ = env.reset(seed=0)
        >>> policy(obs)
        1
        >>> sampled = TaskPolicy(lambda obs: np.array([0.1, 0.9]), seed=0)
        >>> sum(sampled(obs) for _ in range(1000)) > 850
        True

    Change logs:
     * v0.1.0 - Initially added
     * v0.1.0 - ``mode=`` renamed ``sampling=``, as in the wrappers (``mode=`` is deprecated)
     * v0.1.0 - Composite task spaces (:mod:`saei.composite`), from the surrogate or the task env
    """

    def __init__(
        self,
        surrogate_policy: Callable[[Any], Any] | Any,
        sampling: Sampling = "sample",
        seed: int | None = None,
        *,
        env: gym.Env[Any, Any] | None = None,
        mode: Sampling | None = None,
    ) -> None:
        sampling = resolve_sampling(sampling, mode, "TaskPolicy")
        seed = _check_seed(seed)
        predict = getattr(surrogate_policy, "predict", None)
        if callable(predict):
            self._mu: Callable[[Any], Any] = lambda obs: predict(obs, deterministic=True)[0]
        elif callable(surrogate_policy):
            self._mu = surrogate_policy
        else:
            raise TypeError(
                "surrogate_policy must be callable or have a .predict method, "
                f"received {surrogate_policy!r}"
            )
        self.sampling: Sampling = sampling
        self._seed = seed
        self._sampler: ActionSampler | CompositeSampler | None = None
        trained_on = sampler_of(env)
        if isinstance(trained_on, CompositeSampler):
            map_ = trained_on.probability_map
            self._sampler = CompositeSampler(trained_on.layout, map_, sampling, seed)
        elif trained_on is not None:
            self._sampler = ActionSampler(
                trained_on.layout, trained_on.probability_map, sampling, seed
            )
        elif env is not None:
            self._sampler = self._new_sampler(env.action_space)

    @property
    def mode(self) -> Sampling:
        """Deprecated: :attr:`sampling`."""
        warnings.warn(
            "TaskPolicy.mode is deprecated, use TaskPolicy.sampling", DeprecationWarning, 2
        )
        return self.sampling

    def probabilities(self, obs: Any) -> Any:
        """The (normalised) probabilities the policy samples from at ``obs``.

        A vector for a ``Discrete``/``MultiDiscrete`` task; for a composite
        task, the probabilities of every discrete leaf nested as its space
        (see :class:`saei.composite.CompositeSampler`).
        """
        raw = self._mu(obs)
        sampler = self._sampler_for(raw)
        if isinstance(sampler, CompositeSampler):
            return sampler.probabilities(raw)
        return sampler.columns(as_finite_array(raw, (sampler.layout.size,)))

    def __call__(self, obs: Any, action_mask: Any = None) -> Any:
        """The task action at ``obs``; ``action_mask`` removes illegal actions."""
        raw = self._mu(obs)
        return self._sampler_for(raw).draw(raw, action_mask)[0]

    def reseed(self, seed: int | None) -> None:
        """Restarts the policy's sampling stream from ``seed`` (an int >= 0 or ``None``)."""
        seed = _check_seed(seed)
        self._seed = seed
        if self._sampler is not None:
            self._sampler.reseed(seed)

    def _sampler_for(self, raw: Any) -> ActionSampler | CompositeSampler:
        if self._sampler is None:
            # The action must first be a real numeric array (the same error as the
            # wrappers give); then its length fixes Discrete(n).
            try:
                shape = np.shape(raw)
            except Exception:  # np.asarray fails: validated() says why
                shape = (-1,)
            shape = validated(raw, shape).shape
            if len(shape) != 1 or shape[0] == 0:
                raise ValueError(
                    f"surrogate policy must return a non-empty 1-D vector, received {raw!r}"
                )
            self._sampler = self._new_sampler(gym.spaces.Discrete(shape[0]))
        return self._sampler

    def _new_sampler(self, space: gym.Space[Any]) -> ActionSampler | CompositeSampler:
        """The sampler of a task ``space`` with ``"sum"`` normalisation."""
        sampler = surrogate_sampler(space, SimplexNormalization("sum"), self.sampling, True)
        sampler.reseed(self._seed)
        return sampler
