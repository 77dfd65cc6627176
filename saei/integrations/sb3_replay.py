"""One-hot replay for Stable-Baselines3 on the surrogate interface (PSADPG's storage choice).

The buffers here are for ``replay_buffer_class=`` of SB3's DDPG, TD3 and SAC
trained on a surrogate env: each transition keeps the one-hot vector of the
action the env actually sampled (``info["task_action"]``) instead of the
agent's probability vector. Import them from :mod:`saei.integrations.sb3`.

Needs the ``sb3`` extra (``pip install saei[sb3]``); ``import saei`` never
imports this module.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from stable_baselines3.common.buffers import DictReplayBuffer, NStepReplayBuffer, ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from saei.composite import CompositeLayout, task_layout
from saei.spaces import ActionLayout

__all__ = [
    "OneHotDictReplayBuffer",
    "OneHotNStepReplayBuffer",
    "OneHotReplayBuffer",
    "scaled_corners",
    "scaled_one_hot",
]


def scaled_one_hot(task_actions: Sequence[Any], layout: ActionLayout) -> NDArray[np.float32]:
    """The one-hot vectors of task actions, in SB3's scaled action space ``[-1, 1]``.

    Row ``i`` is ``+1`` at the sampled action of each block of env ``i`` and
    ``-1`` elsewhere: the corner of the surrogate action box that chooses that
    action for sure. For a probability env (``Box(0, 1)``) this is exactly
    ``policy.scale_action(one_hot)``; for a logit env (``Box(-b, b)``) it is the
    scaled logit vector ``(b at the action, -b elsewhere)``.

    Args:
        task_actions: one task action per env, as the task env received it
            (an int for ``Discrete``, an array for ``MultiDiscrete``; the
            space's ``start`` is subtracted).
        layout: the task action space's :class:`saei.spaces.ActionLayout`.

    Raises:
        ValueError: an action does not belong to the task action space.

    Example:
        >>> layout = ActionLayout.from_space(spaces.MultiDiscrete([2, 3], start=[0, -1]))
        >>> scaled_one_hot([np.array([1, -1]), np.array([0, 1])], layout)
        array([[-1.,  1.,  1., -1., -1.],
               [ 1., -1., -1., -1.,  1.]], dtype=float32)
    """
    sizes = np.asarray(layout.sizes)
    starts = np.asarray(layout.starts)
    offsets = np.asarray(layout.offsets[:-1])
    out = np.full((len(task_actions), layout.size), -1.0, np.float32)
    for row, action in enumerate(task_actions):
        try:
            values = np.asarray(action).reshape(-1)
        except ValueError:  # ragged: a composite action, say
            values = np.zeros(0)
        malformed = values.shape != sizes.shape or not np.issubdtype(values.dtype, np.integer)
        index = np.zeros(0) if malformed else values.astype(np.int64) - starts
        if malformed or np.any(index < 0) or np.any(index >= sizes):
            raise ValueError(
                f"task action {action!r} of env {row} is not an action of {layout.space}; "
                "pass replay_buffer_kwargs={'task_action_space': <the task env's action "
                "space>} if its start, shape or structure differs"
            )
        out[row, offsets + index] = 1.0
    return out


def _layout_for(
    action_space: spaces.Space[Any], task_action_space: Any
) -> ActionLayout | CompositeLayout:
    if not (isinstance(action_space, spaces.Box) and len(action_space.shape) == 1):
        raise TypeError(
            "one-hot replay needs the 1-D Box action space of a surrogate env, "
            f"received {action_space!r}"
        )
    if not (np.all(np.isfinite(action_space.low)) and np.all(np.isfinite(action_space.high))):
        raise ValueError(f"one-hot replay needs a bounded Box, received {action_space!r}")
    size = int(action_space.shape[0])
    space = spaces.Discrete(size) if task_action_space is None else task_action_space
    layout = task_layout(space)
    if layout.size != size:
        raise ValueError(
            f"task action space {space!r} has {layout.size} surrogate entries, but the "
            f"agent's action space {action_space!r} has {size}"
        )
    return layout


def scaled_corners(
    task_actions: Sequence[Any], layout: CompositeLayout, actions: NDArray[Any]
) -> NDArray[np.float32]:
    """:func:`scaled_one_hot` for a composite task space, ``Box`` parts kept from ``actions``.

    Row ``i`` is ``2 * layout.one_hot(task_actions[i]) - 1`` on the entries of
    discrete leaves (``+1`` at each sampled action and at each bit that was 1)
    and ``actions[i]`` (the agent's scaled action) on the entries of ``Box``
    leaves.

    Args:
        task_actions: one task action per env, each an element of ``layout.space``.
        layout: the task action space's :class:`saei.composite.CompositeLayout`.
        actions: the agent's scaled actions, shape ``(len(task_actions), layout.size)``.

    Raises:
        ValueError: an action does not belong to the task action space.

    Example:
        >>> task = spaces.Tuple([spaces.Discrete(2), spaces.Box(-1, 1)])
        >>> layout = CompositeLayout.from_space(task)
        >>> scaled_corners([(1, np.array([0.5], np.float32))], layout, np.array([[0.2, 0.1, 0.4]]))
        array([[-1. ,  1. ,  0.4]], dtype=float32)
    """
    corners = np.stack([2.0 * layout.one_hot(action) - 1.0 for action in task_actions])
    kept = np.where(layout.discrete_entries, corners, np.reshape(actions, corners.shape))
    return kept.astype(np.float32)


def _relabel(
    layout: ActionLayout | CompositeLayout,
    n_envs: int,
    action: NDArray[Any],
    infos: list[dict[str, Any]],
) -> NDArray[np.float32]:
    if len(infos) != n_envs:
        raise ValueError(f"expected one info dict per env ({n_envs}), received {len(infos)}")
    missing = [i for i, info in enumerate(infos) if "task_action" not in info]
    if missing:
        keys = sorted(infos[missing[0]])
        raise TypeError(
            "OneHotReplayBuffer needs a surrogate env (saei.SurrogateProbabilityEnv or "
            f"saei.SurrogateLogitEnv): the step info of env {missing[0]} has no "
            f"'task_action' (its keys: {keys})"
        )
    task_actions = [info["task_action"] for info in infos]
    if isinstance(layout, CompositeLayout):
        one_hot = scaled_corners(task_actions, layout, action)
    else:
        one_hot = scaled_one_hot(task_actions, layout)
    return one_hot.reshape(np.shape(action)).astype(action.dtype, copy=False)


def _resolve_store(owner: type[_OneHotRelabelling], store: str, critic_input: str | None) -> str:
    """``store``, from the deprecated ``critic_input=`` spelling where given, checked."""
    name = "store"
    if critic_input is not None:
        warnings.warn(
            f"{owner.__name__}(critic_input=...) is deprecated, use store={critic_input!r}",
            DeprecationWarning,
            stacklevel=4,
        )
        name, store = "critic_input", critic_input
    if store not in owner.stores:
        icl = store == "interpolated"
        hint = " (ICL, store='interpolated', needs OneHotReplayBuffer)" if icl else ""
        raise ValueError(
            f"{owner.__name__}: {name} must be one of {owner.stores}, received {store!r}{hint}"
        )
    return store


class _OneHotRelabelling(ReplayBuffer):
    """What the one-hot buffers add to SB3's: the task space's layout, ``store`` and ``add``.

    Cooperative with every SB3 buffer class that derives from ``ReplayBuffer``
    (placed first among the bases, its ``super()`` calls reach that class).
    """

    #: The values of ``store=`` this buffer implements.
    stores: tuple[str, ...] = ("onehot",)

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space[Any],
        action_space: spaces.Space[Any],
        *args: Any,
        task_action_space: spaces.Space[Any] | None = None,
        store: str = "onehot",
        critic_input: str | None = None,
        **kwargs: Any,
    ) -> None:
        self.store = _resolve_store(type(self), store, critic_input)
        if "icl_seed" in kwargs:  # OneHotReplayBuffer takes it, so it never gets here
            raise TypeError(
                f"{type(self).__name__} got icl_seed, which is for store='interpolated' "
                "(ICL), a store of OneHotReplayBuffer only"
            )
        self.layout = _layout_for(action_space, task_action_space)
        super().__init__(buffer_size, observation_space, action_space, *args, **kwargs)

    def add(  # obs is a dict for DictReplayBuffer, as in SB3
        self,
        obs: Any,
        next_obs: Any,
        action: NDArray[Any],
        reward: NDArray[Any],
        done: NDArray[Any],
        infos: list[dict[str, Any]],
    ) -> None:
        """Stores the transitions with ``action`` replaced by the scaled one-hots."""
        action = _relabel(self.layout, self.n_envs, np.asarray(action), infos)
        super().add(obs, next_obs, action, reward, done, infos)


class OneHotReplayBuffer(_OneHotRelabelling):
    """An SB3 ``ReplayBuffer`` that stores the one-hot of the sampled action.

    Pass it as ``replay_buffer_class=`` to DDPG, TD3 or SAC trained on a
    surrogate env. Instead of the agent's (scaled) probability vector, each
    transition keeps the one-hot vector of ``info["task_action"]`` (the action
    the env actually sampled and the task env received) in SB3's scaled action
    space: ``+1`` at the sampled action, ``-1`` elsewhere, i.e.
    ``policy.scale_action(one_hot)`` for a ``Box(0, 1)`` surrogate. This is
    PSADPG's storage choice: the critic learns ``Q(s, a)`` of the discrete
    action taken, while the actor still acts with probability vectors.

    ``Discrete(n, start)`` and ``MultiDiscrete`` task spaces are both handled
    (``MultiDiscrete``: one one-hot block per component, the space's ``start``
    subtracted). Without ``task_action_space`` the task space is taken to be
    ``Discrete(n)`` with ``n`` the length of the agent's action; pass the task
    space through ``replay_buffer_kwargs`` for ``MultiDiscrete`` or a nonzero
    ``start``. Every env of a vectorised env (``n_envs > 1``) is relabelled from
    its own info dict.

    Composite task spaces (:mod:`saei.composite`: ``Tuple``/``Dict`` nestings
    of ``Discrete``, ``MultiDiscrete``, ``MultiBinary`` and ``Box``) need
    ``task_action_space``; every discrete leaf is relabelled (the one-hot of a
    ``Discrete``/``MultiDiscrete`` leaf, the sampled bits of a ``MultiBinary``
    leaf, as ``+1``/``-1``) and the ``Box`` entries keep the agent's action as
    taken (see :func:`scaled_corners`).

    Args:
        buffer_size: as in SB3.
        observation_space: as in SB3.
        action_space: the surrogate env's ``Box`` action space.
        device: as in SB3.
        n_envs: as in SB3.
        optimize_memory_usage: as in SB3.
        handle_timeout_termination: as in SB3.
        task_action_space: the task env's action space (``Discrete``,
            ``MultiDiscrete`` or composite).
        store: ``"onehot"`` (default) or ``"interpolated"`` (ICL, below): the
            name and values of PSADPG's ``store`` setting.
        critic_input: deprecated spelling of ``store`` (a ``DeprecationWarning``).
        icl_seed: seeds the interpolation weights of ``"interpolated"``
            (required there: SB3 does not hand its ``seed=`` to a buffer, and
            library code never draws from NumPy's global stream).

    Raises:
        TypeError: ``action_space`` is not a 1-D ``Box``; ``store="interpolated"``
            without an int ``icl_seed``; or, in :meth:`add`,
            an info dict has no ``"task_action"`` (the env is not a surrogate env).
        ValueError: a negative ``icl_seed``; the task space does not match
            ``action_space``; ``store`` is not one of the two; or a task action is
            not in the task space.

    Example:
        >>> import saei
        >>> env = saei.make("CartPole-v1")
        >>> buffer = OneHotReplayBuffer(8, env.observation_space, env.action_space, device="cpu")
        >>> obs, _ = env.reset(seed=0)
        >>> next_obs, reward, terminated, _, info = env.step(np.array([0.3, 0.7], np.float32))
        >>> agent_action = np.array([[-0.4, 0.4]], np.float32)  # scale_action([0.3, 0.7])
        >>> buffer.add(obs[None], next_obs[None], agent_action, np.array([reward]),
        ...            np.array([terminated]), [info])
        >>> info["task_action"], buffer.actions[0]
        (1, array([[-1.,  1.]], dtype=float32))

    With a learner: ``TD3("MlpPolicy", env, replay_buffer_class=OneHotReplayBuffer)``
    (trained in ``tests/test_sb3_buffer.py``, not here: doctests do not train).

    Interpolated critic learning (``store="interpolated"``): DA-AC's
    ICL (He, Mahmood & White, "Distributions as Actions", arXiv 2506.16608).
    The buffer also keeps the agent's own action (U_t, in SB3's scaled space,
    as SB3 passes it to ``add``) and every sampled minibatch gives the critic
    ``w * U_t + (1 - w) * one_hot`` with ``w ~ U[0, 1]`` drawn afresh per
    sampled transition (from the buffer's own generator, seeded with
    ``icl_seed``; it also draws the env index when ``n_envs > 1``). The
    n-step and ``Dict`` variants store one-hots only. Linear
    interpolation commutes with SB3's affine scaling, so this is the same
    point in the env's action box. ``actions`` still holds the one-hots.
    For a composite task space only the entries of discrete leaves are
    interpolated (a ``MultiBinary`` bit between the agent's probability and
    the sampled bit); ``Box`` entries are the agent's action as taken.

    >>> icl = OneHotReplayBuffer(8, env.observation_space, env.action_space, device="cpu",
    ...                          store="interpolated", icl_seed=0)
    >>> icl.add(obs[None], next_obs[None], agent_action, np.array([reward]),
    ...         np.array([terminated]), [info])
    >>> x = icl.sample(4).actions  # between [-0.4, 0.4] and the one-hot [-1, 1]
    >>> bool(((x[:, 0] >= -1) & (x[:, 0] <= -0.4)).all() and (x.sum(1).abs() < 1e-6).all())
    True

    Change logs:
     * v0.1.0 - Initially added
     * v0.1.0 - Composite task spaces: every discrete leaf relabelled, ``Box``
       entries kept as taken (also under ``store="interpolated"``)
     * v0.1.0 - ``critic_input=`` renamed ``store=``, PSADPG's name (``critic_input=`` is
       deprecated); ``store="interpolated"`` requires ``icl_seed``
    """

    stores = ("onehot", "interpolated")

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space[Any],
        action_space: spaces.Space[Any],
        *args: Any,
        icl_seed: int | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(buffer_size, observation_space, action_space, *args, **kwargs)
        self.agent_actions: NDArray[Any] | None = None
        if self.store == "interpolated":
            self.agent_actions = np.zeros_like(self.actions)
            if isinstance(icl_seed, bool) or not isinstance(icl_seed, int) or icl_seed < 0:
                # SB3 passes no seed to its buffers: the caller gives this one
                error = (
                    TypeError
                    if isinstance(icl_seed, bool) or not isinstance(icl_seed, int)
                    else ValueError
                )
                raise error(
                    f"{type(self).__name__}: store='interpolated' needs icl_seed=INT >= 0, the "
                    "seed of the interpolation weights (pass the model's seed in "
                    f"replay_buffer_kwargs), received {icl_seed!r}"
                )
            self.icl_rng = np.random.default_rng(icl_seed)

    def add(
        self,
        obs: Any,
        next_obs: Any,
        action: NDArray[Any],
        reward: NDArray[Any],
        done: NDArray[Any],
        infos: list[dict[str, Any]],
    ) -> None:
        """Stores the one-hots (and, for ICL, the agent's own actions too)."""
        if self.agent_actions is not None:
            self.agent_actions[self.pos] = np.asarray(action).reshape(self.agent_actions.shape[1:])
        super().add(obs, next_obs, action, reward, done, infos)

    def _get_samples(self, batch_inds: NDArray[Any], env: Any = None) -> ReplayBufferSamples:
        if self.agent_actions is None:
            return super()._get_samples(batch_inds, env)
        envs = self.icl_rng.integers(0, self.n_envs, size=len(batch_inds))
        if self.optimize_memory_usage:
            next_obs = self.observations[(batch_inds + 1) % self.buffer_size, envs]
        else:
            next_obs = self.next_observations[batch_inds, envs]
        w = self.icl_rng.random((len(batch_inds), 1)).astype(self.actions.dtype)
        one_hot = self.actions[batch_inds, envs]
        actions = w * self.agent_actions[batch_inds, envs] + (1 - w) * one_hot
        if isinstance(self.layout, CompositeLayout):  # Box entries: the action as taken
            actions = np.where(self.layout.discrete_entries, actions, one_hot)
        dones = self.dones[batch_inds, envs] * (1 - self.timeouts[batch_inds, envs])
        data = (
            self._normalize_obs(self.observations[batch_inds, envs], env),
            actions,
            self._normalize_obs(next_obs, env),
            dones.reshape(-1, 1),
            self._normalize_reward(self.rewards[batch_inds, envs].reshape(-1, 1), env),
        )
        # SB3's own line: its _normalize_obs is typed as returning dict observations too
        return ReplayBufferSamples(*map(self.to_torch, data))  # type: ignore[arg-type, unused-ignore]


class OneHotNStepReplayBuffer(_OneHotRelabelling, NStepReplayBuffer):
    """:class:`OneHotReplayBuffer` with n-step returns (SB3's ``NStepReplayBuffer``).

    SB3 sets up n-step returns (``n_steps=`` of DDPG/TD3/SAC) only for its own
    buffer; with a custom ``replay_buffer_class`` pass them here instead:
    ``replay_buffer_kwargs={"n_steps": 5, "gamma": 0.99}`` (use the model's
    ``gamma``). Sparse or delayed rewards (Acrobot-v1) propagate much faster.

    Args:
        buffer_size: as in SB3.
        observation_space: as in SB3.
        action_space: the surrogate env's ``Box`` action space.
        device: as in SB3.
        n_envs: as in SB3.
        optimize_memory_usage: as in SB3.
        handle_timeout_termination: as in SB3.
        n_steps: steps summed into each return.
        gamma: discount of those steps (the model's ``gamma``).
        task_action_space: the task env's action space (``Discrete``,
            ``MultiDiscrete`` or composite).
        store: ``"onehot"`` only: ICL (``"interpolated"``) needs
            :class:`OneHotReplayBuffer`, and is refused here with a ``ValueError``.

    Example:
        >>> import saei
        >>> from stable_baselines3 import SAC
        >>> model = SAC("MlpPolicy", saei.make("Acrobot-v1"), policy_kwargs={"net_arch": [8]},
        ...             replay_buffer_class=OneHotNStepReplayBuffer,
        ...             replay_buffer_kwargs={"n_steps": 5, "gamma": 0.99})
        >>> type(model.replay_buffer).__name__, model.replay_buffer.n_steps
        ('OneHotNStepReplayBuffer', 5)

    ``model.learn(...)`` then stores one-hots with 5-step returns (trained in
    ``tests/test_sb3_buffer.py``, not here: doctests do not train).

    Change logs:
     * v0.1.0 - Initially added
     * v0.1.0 - Composite task spaces, as :class:`OneHotReplayBuffer`
    """


class OneHotDictReplayBuffer(_OneHotRelabelling, DictReplayBuffer):
    """:class:`OneHotReplayBuffer` for ``Dict`` observation spaces (SB3's ``DictReplayBuffer``).

    Args:
        buffer_size: as in SB3.
        observation_space: a ``Dict`` space.
        action_space: the surrogate env's ``Box`` action space.
        device: as in SB3.
        n_envs: as in SB3.
        optimize_memory_usage: as in SB3.
        handle_timeout_termination: as in SB3.
        task_action_space: the task env's action space (``Discrete``,
            ``MultiDiscrete`` or composite).
        store: ``"onehot"`` only: ICL (``"interpolated"``) needs
            :class:`OneHotReplayBuffer`, and is refused here with a ``ValueError``.

    Example:
        >>> obs_space = spaces.Dict({"x": spaces.Box(-1, 1, (3,))})
        >>> buffer = OneHotDictReplayBuffer(4, obs_space, spaces.Box(0, 1, (3,)), device="cpu")
        >>> obs = {"x": np.zeros((1, 3), np.float32)}
        >>> buffer.add(obs, obs, np.zeros((1, 3)), np.zeros(1), np.zeros(1), [{"task_action": 2}])
        >>> buffer.actions[0]
        array([[-1., -1.,  1.]], dtype=float32)

    Change logs:
     * v0.1.0 - Initially added
     * v0.1.0 - Composite task spaces, as :class:`OneHotReplayBuffer`
    """
