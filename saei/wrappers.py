"""Surrogate wrappers: a discrete-action env behind a continuous action space.

The agent emits a continuous action (a point of the simplex, or logits); the
wrapper maps it to probabilities, samples the discrete action with its own
generator (the agent never sees how) and steps the task env with it. This is
the surrogate agent-environment interface of Wang & Jing: any continuous-control
learner can act in any ``Discrete`` or ``MultiDiscrete`` env, and in any
nesting of ``Discrete``, ``MultiDiscrete``, ``MultiBinary`` and ``Box`` leaves
in ``Tuple``/``Dict`` spaces (:mod:`saei.composite`).
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
from gymnasium.core import ObsType

from saei.composite import CompositeLayout, CompositeSampler, surrogate_sampler
from saei.sampling import ActionSampler, Sampling, python_seed
from saei.simplex import (
    Normalization,
    ProbabilityMap,
    SimplexNormalization,
    TemperedSoftmax,
    positive_finite,
)
from saei.spaces import symmetric_bounds

__all__ = ["SurrogateLogitEnv", "SurrogateProbabilityEnv", "sampler_of"]


def sampler_of(env: Any) -> ActionSampler | CompositeSampler | None:
    """The sampler of the outermost surrogate wrapper in ``env``'s wrapper chain.

    Its layout and probability map are what :class:`saei.TaskPolicy` reuses to
    act on the task env as the surrogate env did: an
    :class:`saei.sampling.ActionSampler` for a ``Discrete``/``MultiDiscrete``
    task, a :class:`saei.composite.CompositeSampler` for a composite one;
    ``None`` when ``env`` holds no surrogate wrapper.

    Example:
        >>> import gymnasium as gym
        >>> sampler_of(SurrogateLogitEnv(gym.make("CartPole-v1"))).layout.size
        2
        >>> sampler_of(gym.make("CartPole-v1")) is None
        True
    """
    while isinstance(env, gym.Wrapper):
        if isinstance(env, _SurrogateEnv):
            return env.sampler
        env = env.env
    return None


class _SurrogateEnv(gym.ActionWrapper[ObsType, Any, Any]):
    """Shared mechanics of the surrogate wrappers: sampling, seeding, masks, info."""

    def __init__(
        self,
        env: gym.Env[ObsType, Any],
        probability_map: ProbabilityMap,
        sampling: Sampling,
        respect_action_mask: bool,
        low: float,
        high: float,
    ) -> None:
        sampler = surrogate_sampler(
            env.action_space, probability_map, sampling, respect_action_mask
        )
        gym.ActionWrapper.__init__(self, env)
        self.sampler = sampler
        self.respect_action_mask = respect_action_mask
        self.action_space = sampler.layout.surrogate_space(low, high)
        #: Which slice of the surrogate action is which leaf of the task's action space.
        self.layout = CompositeLayout.from_space(env.action_space)
        self._mask: Any = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[ObsType, dict[str, Any]]:
        """Resets the task env; ``seed`` also reseeds the wrapper's sampling stream.

        The sampling stream is derived from ``seed`` but differs from the
        stream of an env seeded with it. ``reset()`` without a seed keeps the
        stream going. A NumPy integer seed is passed on as an ``int``; the
        stream is reseeded only once the task env's reset has succeeded, so a
        seed the task env refuses leaves the stream as it was.
        """
        seed = python_seed(seed)
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            self.sampler.reseed(seed)
        self._mask = info.get("action_mask") if self.respect_action_mask else None
        return obs, info

    def step(self, action: Any) -> tuple[ObsType, SupportsFloat, bool, bool, dict[str, Any]]:
        """Samples a task action from ``action`` and steps the task env with it.

        Raises:
            ValueError: ``action`` is not a finite numeric vector of the action
                space's length; the task env is not stepped.
        """
        task_action, probs = self.sampler.draw(action, self._mask)
        obs, reward, terminated, truncated, info = self.env.step(task_action)
        info["task_action"] = task_action
        info["action_probs"] = probs
        if self.respect_action_mask:
            self._mask = info.get("action_mask")
        return obs, reward, terminated, truncated, info

    def action(self, action: Any) -> Any:
        """The task action sampled for ``action`` (draws from the sampling stream)."""
        return self.sampler.draw(action, self._mask)[0]


class SurrogateProbabilityEnv(_SurrogateEnv[ObsType], gym.utils.RecordConstructorArgs):
    """Lets an agent act with a probability vector; the env samples the action.

    The action space becomes ``Box(0, 1, (n,), float32)`` for ``Discrete(n)``
    (any ``start``), or one such block per component, concatenated, for
    ``MultiDiscrete(nvec)``. Each step the action is turned into a probability
    vector (per block), the task action is drawn from it with the wrapper's own
    generator, and the task env is stepped with it.

    Off-simplex actions are handled by ``normalization``:

    * ``"sum"`` (default): negative entries are clipped to 0 and the vector is
      divided by its sum; a vector with no positive entry means uniform.
      Entries near the float64 maximum are rescaled first (no overflow).
    * ``"project"``: the Euclidean projection onto the simplex.
    * ``"strict"``: only probability vectors (entries >= 0 summing to 1 within
      ``n * eps`` of the narrowest float format that holds them, so float16
      and float32 agents' vectors pass: ``saei.simplex.strict_tolerance``)
      are accepted; anything else raises
      ``ValueError``. Random points of the Box are rejected, so Gymnasium's
      ``check_env`` fails on this mode by design.

    In every mode, NaN, infinities, a wrong length, non-numeric or ragged input
    raise ``ValueError`` naming the value, and the task env is not stepped.

    ``sampling="greedy"`` takes the most likely action instead of sampling (the
    first one on ties): use it to evaluate a learned policy deterministically.

    With ``respect_action_mask=True`` and a task env that reports
    ``info["action_mask"]`` (Gymnasium's Taxi does), the mass of actions masked
    in the current state is removed before sampling; if the allowed actions
    carry no mass, the action is uniform over them. ``info["action_probs"]``
    shows the masked vector. A mask holds 0 or 1 in every entry (1: allowed)
    and allows at least one action per component; any other mask (NaN or
    ``None`` entries, all zeros) raises ``ValueError`` naming it at the next
    step, before the task env is stepped: no legal action is left to send.

    Every step adds ``info["task_action"]`` (what the task env received) and
    ``info["action_probs"]`` (the float64 probabilities it was sampled from).
    Sampling uses a generator of the wrapper's own, reseeded by every
    ``reset(seed=...)``; the task env's random stream is untouched.

    Composite task spaces (any nesting of ``Discrete``, ``MultiDiscrete``,
    ``MultiBinary`` and ``Box`` in ``Tuple``/``Dict``) get one flat box in
    Gymnasium's flattening order: a simplex block per discrete choice, the
    probability of a 1 per ``MultiBinary`` bit, and ``Box`` leaves with their
    own bounds, clipped (to those and to their dtype's finite range, so never
    ``inf``) and passed through; both info entries are then nested
    as the task space (see :mod:`saei.composite` for the layout and the
    accepted mask structure). ``env.layout`` says which slice is which leaf.

    Args:
        env: an env with a ``Discrete``, ``MultiDiscrete`` or composite action
            space (anything else raises ``TypeError``).
        normalization: ``"sum"``, ``"project"`` or ``"strict"``.
        sampling: ``"sample"`` or ``"greedy"``.
        respect_action_mask: honour ``info["action_mask"]`` if the env gives one.

    Example:
        >>> import gymnasium as gym
        >>> import numpy as np
        >>> env = SurrogateProbabilityEnv(gym.make("CartPole-v1"))
        >>> env.action_space
        Box(0.0, 1.0, (2,), float32)
        >>> obs, info = env.reset(seed=42)
        >>> obs, reward, terminated, truncated, info = env.step(np.array([0.2, 0.6]))
        >>> info["action_probs"]
        array([0.25, 0.75])
        >>> info["task_action"] in (0, 1)
        True
        >>> env.step(np.array([0.5, np.nan]))
        Traceback (most recent call last):
        ...
        ValueError: surrogate action must be finite, received array([0.5, nan])

    Change logs:
     * v0.1.0 - Initially added
     * v0.1.0 - Actions are validated after the cast to float64 (object arrays, NumPy-unreadable
       input and values beyond float64 raise ``ValueError``); one normalisation rule, bit for bit,
       for every input type; strict mode's tolerance is ``n * eps`` of the entries' float format;
       ``reset`` accepts NumPy integer seeds and reseeds only after the task env's reset
     * v0.1.0 - Composite task spaces (``Tuple``/``Dict`` of ``Discrete``, ``MultiDiscrete``,
       ``MultiBinary`` and ``Box`` leaves) behind one flat box; ``env.layout``
    """

    def __init__(
        self,
        env: gym.Env[ObsType, Any],
        *,
        normalization: Normalization = "sum",
        sampling: Sampling = "sample",
        respect_action_mask: bool = True,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self,
            normalization=normalization,
            sampling=sampling,
            respect_action_mask=respect_action_mask,
        )
        _SurrogateEnv.__init__(
            self,
            env,
            SimplexNormalization(normalization),
            sampling,
            respect_action_mask,
            0.0,
            1.0,
        )
        self.normalization: Normalization = normalization


class SurrogateLogitEnv(_SurrogateEnv[ObsType], gym.utils.RecordConstructorArgs):
    """Lets an agent act with logits; the env samples from their softmax.

    The action space becomes ``Box(-bound, bound, (n,), float32)`` (one block
    per component for ``MultiDiscrete``) and the probabilities are
    ``softmax(action / temperature)``. Actions outside the box are not clipped
    (the softmax of any finite vector is defined); NaN, infinities and
    mis-shaped input raise ``ValueError``. Sampling, seeding, masks and the
    info keys are those of :class:`SurrogateProbabilityEnv`.

    Args:
        env: an env with a ``Discrete``, ``MultiDiscrete`` or composite action
            space (a ``MultiBinary`` bit is a logit: ``sigmoid(x / temperature)``).
        temperature: a positive finite real dividing the logits (an ``int``,
            ``float`` or NumPy scalar; not a ``bool``).
        bound: half-width of the action box (a positive finite real, likewise,
            within float32's normal range: the box is float32).
        sampling: ``"sample"`` or ``"greedy"``.
        respect_action_mask: honour ``info["action_mask"]`` if the env gives one.

    Example:
        >>> import gymnasium as gym
        >>> import numpy as np
        >>> env = SurrogateLogitEnv(gym.make("CartPole-v1"), bound=5.0)
        >>> env.action_space
        Box(-5.0, 5.0, (2,), float32)
        >>> _ = env.reset(seed=0)
        >>> info = env.step(np.array([0.0, np.log(3.0)]))[-1]
        >>> info["action_probs"]
        array([0.25, 0.75])

    Change logs:
     * v0.1.0 - Initially added
     * v0.1.0 - ``temperature`` and ``bound`` accept any positive finite real (NumPy scalars), not
       ``bool``
     * v0.1.0 - Composite task spaces; a ``MultiBinary`` bit is one logit
    """

    def __init__(
        self,
        env: gym.Env[ObsType, Any],
        *,
        temperature: float = 1.0,
        bound: float = 10.0,
        sampling: Sampling = "sample",
        respect_action_mask: bool = True,
    ) -> None:
        low, high = symmetric_bounds(bound)
        temperature = positive_finite(temperature, "temperature")
        gym.utils.RecordConstructorArgs.__init__(  # as floats: NumPy scalars are not JSON
            self,
            temperature=temperature,
            bound=high,
            sampling=sampling,
            respect_action_mask=respect_action_mask,
        )
        _SurrogateEnv.__init__(
            self,
            env,
            TemperedSoftmax(temperature),
            sampling,
            respect_action_mask,
            low,
            high,
        )
        self.temperature = float(temperature)
