"""Surrogate wrappers for ``gymnasium.vector`` envs, with batched sampling.

One wrapper around the whole vector env (``SyncVectorEnv``, ``AsyncVectorEnv``
or a custom vector env such as ``make_vec(..., vectorization_mode=
"vector_entry_point")``): all sub-envs' actions are validated, normalised and
sampled together, with one generator of the wrapper's own (in one NumPy pass;
up to 16 unmasked ``Discrete`` sub-envs row by row in pure Python, which is
cheaper there and gives the same bits and draws).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorActionWrapper, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from saei.composite import CompositeLayout, CompositeSampler, surrogate_sampler
from saei.sampling import Sampling, python_seed
from saei.simplex import Normalization, ProbabilityMap, SimplexNormalization, TemperedSoftmax
from saei.spaces import symmetric_bounds

__all__ = ["SurrogateLogitVectorEnv", "SurrogateProbabilityVectorEnv"]


class _SurrogateVectorEnv(VectorActionWrapper):
    """Shared mechanics of the vector surrogate wrappers."""

    def __init__(
        self,
        env: VectorEnv,
        probability_map: ProbabilityMap,
        sampling: Sampling,
        respect_action_mask: bool,
        low: float,
        high: float,
    ) -> None:
        sampler = surrogate_sampler(
            env.single_action_space, probability_map, sampling, respect_action_mask
        )
        super().__init__(env)
        self.sampler = sampler
        self.respect_action_mask = respect_action_mask
        self.single_action_space = sampler.layout.surrogate_space(low, high)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        #: Which slice of a sub-env's surrogate action is which leaf of its task action space.
        self.layout = CompositeLayout.from_space(env.single_action_space)
        mode = env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        self._next_step_autoreset = mode == AutoresetMode.NEXT_STEP
        self._ended = np.zeros(self.num_envs, dtype=np.bool_)
        self._masks: NDArray[Any] | None = None

    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[Any, dict[str, Any]]:
        """Resets the sub-envs; ``seed`` (an int or one per env) reseeds the sampling.

        NumPy integers are passed on as ``int``; the sampling is reseeded only
        once the sub-envs' reset has succeeded. With ``options={"reset_mask":
        ...}`` only the sub-envs it marks are reset, and the others keep their
        action masks.
        """
        seed = python_seed(seed)
        # Read first: SyncVectorEnv pops it from the options.
        reset_mask = None if options is None else options.get("reset_mask")
        obs, infos = self.env.reset(seed=seed, options=options)  # type: ignore[arg-type, unused-ignore]
        seeds = [s for s in seed if s is not None] if isinstance(seed, Sequence) else seed
        if seeds is not None and seeds != []:
            self.sampler.reseed(seeds)
        if reset_mask is None:
            self._ended[:] = False
            self._masks = self._read_masks(infos)
        else:
            reset = np.asarray(reset_mask, dtype=np.bool_)
            self._ended[reset] = False
            self._masks = self._kept_masks(self._read_masks(infos), reset)
        return obs, infos

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        """Samples one task action per sub-env and steps them all.

        Adds ``infos["task_action"]`` (shape ``(num_envs, ...)``) and
        ``infos["action_probs"]`` (``(num_envs, n)``, float64) with their
        ``_``-prefixed masks. Under ``NEXT_STEP`` autoreset a sub-env that is
        being reset ignores its action, so its ``_task_action`` entry is False
        (and the mask of its last step is not read).

        Raises:
            ValueError: ``actions`` is not a finite array of shape
                ``(num_envs, n)``, or a sub-env reported an action mask that the
                single-env wrapper refuses (an entry not 0 or 1, a component
                with nothing allowed; the message names its row); no sub-env
                is stepped. (A composite space's masks are read, and refused,
                as they arrive: in the step or reset that reports them.)
        """
        task_actions, probs = self.sampler.draw_batch(actions, self._masks, self.num_envs)
        obs, rewards, terminations, truncations, infos = self.env.step(task_actions)
        acted = ~self._ended if self._next_step_autoreset else np.ones(self.num_envs, np.bool_)
        infos["task_action"], infos["_task_action"] = task_actions, acted
        infos["action_probs"], infos["_action_probs"] = probs, acted
        self._ended = np.logical_or(terminations, truncations)
        self._masks = self._read_masks(infos)
        return obs, rewards, terminations, truncations, infos

    def actions(self, actions: Any) -> Any:
        """The task actions sampled for ``actions`` (draws from the sampling stream)."""
        return self.sampler.draw_batch(actions, self._masks, self.num_envs)[0]

    def _kept_masks(
        self, fresh: NDArray[Any] | None, reset: NDArray[np.bool_]
    ) -> NDArray[Any] | None:
        """The masks after a partial reset: ``fresh`` where ``reset``, the old ones elsewhere."""
        if self._masks is None:
            return fresh
        result: NDArray[Any] = np.where(
            reset[:, None], True if fresh is None else fresh, self._masks
        )
        return result

    def _read_masks(self, infos: dict[str, Any]) -> NDArray[Any] | None:
        """The action masks of the sub-envs for the next step, one row each.

        Sub-envs that report no mask allow every action, and so do those whose
        next action is ignored (under ``NEXT_STEP``, an episode that just
        ended: its last mask may allow nothing).
        """
        if not self.respect_action_mask or "action_mask" not in infos:
            return None
        reported = np.asarray(infos.get("_action_mask", np.ones(self.num_envs, np.bool_)))
        if self._next_step_autoreset:
            reported = reported & ~self._ended
        if isinstance(self.sampler, CompositeSampler):
            return self.sampler.vector_masks(infos["action_mask"], reported)
        masks = np.asarray(infos["action_mask"]).reshape(self.num_envs, -1)
        # As reported: the sampler validates them once, when it draws with them.
        used: NDArray[Any] = np.where(reported[:, None], masks, True)
        return used


class SurrogateProbabilityVectorEnv(_SurrogateVectorEnv):
    """:class:`saei.SurrogateProbabilityEnv` for a whole vector env at once.

    ``single_action_space`` is the per-env simplex box and ``action_space`` its
    batch; options and their meaning are those of the single-env wrapper.

    Args:
        env: a vector env whose ``single_action_space`` is ``Discrete``,
            ``MultiDiscrete`` or composite (task actions and probabilities
            then come in Gymnasium's batched form of that space).
        normalization: ``"sum"``, ``"project"`` or ``"strict"``.
        sampling: ``"sample"`` or ``"greedy"``.
        respect_action_mask: honour ``infos["action_mask"]`` where reported.

    Example:
        >>> import gymnasium as gym
        >>> import numpy as np
        >>> envs = SurrogateProbabilityVectorEnv(gym.make_vec("CartPole-v1", num_envs=3))
        >>> envs.action_space
        Box(0.0, 1.0, (3, 2), float32)
        >>> _ = envs.reset(seed=0)
        >>> infos = envs.step(np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 3.0]]))[-1]
        >>> infos["task_action"][:2], infos["action_probs"][2]
        (array([0, 1]), array([0.25, 0.75]))
        >>> envs.close()

    Change logs:
     * v0.1.0 - Initially added
     * v0.1.0 - With one sub-env, draws the same task actions as
       :class:`saei.SurrogateProbabilityEnv` for the same seed
     * v0.1.0 - Composite task spaces, in Gymnasium's batched form; ``env.layout``
    """

    def __init__(
        self,
        env: VectorEnv,
        *,
        normalization: Normalization = "sum",
        sampling: Sampling = "sample",
        respect_action_mask: bool = True,
    ) -> None:
        super().__init__(
            env, SimplexNormalization(normalization), sampling, respect_action_mask, 0.0, 1.0
        )
        self.normalization: Normalization = normalization


class SurrogateLogitVectorEnv(_SurrogateVectorEnv):
    """:class:`saei.SurrogateLogitEnv` for a whole vector env at once.

    Args:
        env: a vector env whose ``single_action_space`` is ``Discrete``,
            ``MultiDiscrete`` or composite (task actions and probabilities
            then come in Gymnasium's batched form of that space).
        temperature: a positive float dividing the logits.
        bound: half-width of the per-env action box (a positive finite real
            within float32's normal range).
        sampling: ``"sample"`` or ``"greedy"``.
        respect_action_mask: honour ``infos["action_mask"]`` where reported.

    Example:
        >>> import gymnasium as gym
        >>> import numpy as np
        >>> envs = gym.make_vec("CartPole-v1", num_envs=2)
        >>> envs = SurrogateLogitVectorEnv(envs, sampling="greedy")
        >>> _ = envs.reset(seed=0)
        >>> envs.step(np.array([[2.0, 0.0], [0.0, 2.0]]))[-1]["task_action"]
        array([0, 1])
        >>> envs.close()

    Change logs:
     * v0.1.0 - Initially added
     * v0.1.0 - Composite task spaces, in Gymnasium's batched form; ``env.layout``
    """

    def __init__(
        self,
        env: VectorEnv,
        *,
        temperature: float = 1.0,
        bound: float = 10.0,
        sampling: Sampling = "sample",
        respect_action_mask: bool = True,
    ) -> None:
        low, high = symmetric_bounds(bound)
        super().__init__(
            env,
            TemperedSoftmax(temperature),
            sampling,
            respect_action_mask,
            low,
            high,
        )
        self.temperature = float(temperature)
