"""Stable-Baselines3 policies made for the simplex: an actor on it, a critic exact for it.

Through :class:`saei.SurrogateProbabilityEnv` the surrogate Q-function is
linear in each probability block: the env draws every discrete choice
independently, so ``Q(s, p) = sum_a prod_b p_b(a_b) q(s, a)`` over the joint
task actions ``a`` (one block: ``Q(s, p) = p . q(s)``; docs/theorem.md). A
generic critic that concatenates ``p`` to the state has to learn that shape,
and when it is trained on one-hot actions only (:class:`OneHotReplayBuffer`) it
must extrapolate to the interior points where the actor's gradient reads it.

* :class:`SimplexCritic` computes that form exactly: a network maps the state
  (and the entries of ``Box`` leaves, which are passed through) to the table
  ``q(s, .)`` of the joint discrete actions; the action is first normalised as
  the env normalises it (``"sum"``: negative entries clipped, divided by the
  sum; no positive entry: uniform), so the critic reads what the env samples
  from, noise and rounding included.
* :class:`SimplexTD3Policy` (TD3 and DDPG): an actor that ends in a softmax per
  simplex block, a sigmoid per ``MultiBinary`` bit and SB3's tanh on ``Box``
  leaves, so its actions lie on the simplex inside the env's ``Box``; critics
  :class:`SimplexCritic`. ``ent_coef`` adds ``ent_coef * H(mu(s))`` to the
  actor's objective (SB3's TD3 and DDPG read ``q1_forward`` only there);
  ``ent_coef="auto"`` is learned toward a target entropy by the callback
  :class:`SimplexEntropyTarget`, as SAC learns its alpha.
* :class:`SimplexSACPolicy` (SAC): SB3's squashed-Gaussian actor, critics
  :class:`SimplexCritic`.
* :class:`SimplexFloorNoise`: an ``ActionNoise`` for TD3 and DDPG that mixes
  each simplex block with the uniform distribution, ``eps`` annealed linearly
  (a probability floor, as PSADPG's and DQN's epsilon).

The task action space (``policy_kwargs={"task_action_space": ...}``, the same
name as :class:`OneHotReplayBuffer`'s argument) gives the blocks; the default
is one ``Discrete`` block over the whole action. The joint table has
``prod(sizes)`` entries and is capped at :data:`MAX_JOINT_ACTIONS`.

Example:
    >>> import gymnasium as gym
    >>> import saei
    >>> from stable_baselines3 import TD3
    >>> from saei.integrations.sb3 import OneHotReplayBuffer
    >>> env = saei.make("CartPole-v1")
    >>> model = TD3(SimplexTD3Policy, env, replay_buffer_class=OneHotReplayBuffer, seed=0)
    >>> p = model.predict(env.reset(seed=0)[0])[0]  # what the env samples from
    >>> bool(abs(p.sum() - 1.0) < 1e-5), type(model.critic).__name__
    (True, '_EntropyBonusCritic')
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from numpy.typing import NDArray
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.policies import BaseModel
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, create_mlp
from stable_baselines3.sac.policies import SACPolicy
from stable_baselines3.td3.policies import Actor, TD3Policy
from torch import nn

from saei.composite import CompositeLayout, task_layout

__all__ = [
    "MAX_JOINT_ACTIONS",
    "SimplexBlocks",
    "SimplexCritic",
    "SimplexEntropyTarget",
    "SimplexFloorNoise",
    "SimplexSACPolicy",
    "SimplexTD3Policy",
]

#: The largest joint discrete action table :class:`SimplexCritic` builds.
MAX_JOINT_ACTIONS = 4096


@dataclass(frozen=True)
class SimplexBlocks:
    """Where the simplex blocks, Bernoulli bits and ``Box`` entries of a surrogate action lie.

    Args:
        simplex: one ``slice`` per categorical block (``Discrete`` leaf or
            ``MultiDiscrete`` component).
        bernoulli: indices of ``MultiBinary`` bits (each a two-way choice).
        box: indices of entries passed through to ``Box`` leaves.
        size: the surrogate action's length.

    Example:
        >>> b = SimplexBlocks.from_space(spaces.Tuple([spaces.MultiDiscrete([2, 3]),
        ...                                            spaces.MultiBinary(1), spaces.Box(0, 1)]))
        >>> b.simplex, b.bernoulli, b.box, b.joint_size
        ((slice(0, 2, None), slice(2, 5, None)), (5,), (6,), 12)
    """

    simplex: tuple[slice, ...]
    bernoulli: tuple[int, ...]
    box: tuple[int, ...]
    size: int

    @classmethod
    def from_space(cls, task_action_space: spaces.Space[Any]) -> SimplexBlocks:
        """The blocks of a task action space (``TypeError`` with no discrete part)."""
        layout = task_layout(task_action_space)
        if not isinstance(layout, CompositeLayout):
            offsets = layout.offsets
            blocks = tuple(slice(a, b) for a, b in zip(offsets[:-1], offsets[1:], strict=True))
            return cls(blocks, (), (), layout.size)
        simplex: list[slice] = []
        bernoulli: list[int] = []
        box: list[int] = []
        for leaf in layout.leaves:
            if isinstance(leaf.space, spaces.Box):
                box.extend(range(leaf.start, leaf.stop))
            elif isinstance(leaf.space, spaces.MultiBinary):
                bernoulli.extend(range(leaf.start, leaf.stop))
            else:
                sizes = leaf.space.nvec.ravel() if hasattr(leaf.space, "nvec") else [leaf.space.n]
                start = leaf.start
                for n in sizes:
                    simplex.append(slice(start, start + int(n)))
                    start += int(n)
        return cls(tuple(simplex), tuple(bernoulli), tuple(box), layout.size)

    @property
    def joint_size(self) -> int:
        """The number of joint discrete actions (entries of the critic's table)."""
        sizes = [s.stop - s.start for s in self.simplex] + [2] * len(self.bernoulli)
        return math.prod(sizes)

    def factors(self, x: th.Tensor) -> list[th.Tensor]:
        """The env's distributions of each choice in ``x`` (``(B, size)``, on ``[0, 1]``).

        Simplex blocks are normalised as the env's ``"sum"`` normalisation does;
        a Bernoulli bit ``b`` becomes ``(1 - b, b)``.
        """
        out = []
        for block in self.simplex:
            w = x[:, block].clamp(min=0.0)
            total = w.sum(dim=1, keepdim=True)
            uniform = th.full_like(w, 1.0 / w.shape[1])
            out.append(th.where(total > 0, w / total.clamp(min=1e-30), uniform))
        for i in self.bernoulli:
            b = x[:, i : i + 1].clamp(0.0, 1.0)
            out.append(th.cat([1.0 - b, b], dim=1))
        return out

    def joint(self, x: th.Tensor) -> th.Tensor:
        """The joint distribution over discrete actions, ``(B, joint_size)``: the outer product."""
        factors = self.factors(x)
        joint = factors[0]
        for f in factors[1:]:
            joint = (joint.unsqueeze(2) * f.unsqueeze(1)).flatten(1)
        return joint

    def entropy(self, x: th.Tensor) -> th.Tensor:
        """The entropy in nats of the env's distribution at ``x``, ``(B, 1)`` (sum over choices)."""
        terms = [-(f * th.log(f.clamp(min=1e-12))).sum(dim=1) for f in self.factors(x)]
        return th.stack(terms, dim=1).sum(dim=1, keepdim=True)


def _blocks(
    action_space: spaces.Space[Any],
    task_action_space: spaces.Space[Any] | None,
    joint_table: bool = True,
) -> SimplexBlocks:
    if not (isinstance(action_space, spaces.Box) and len(action_space.shape) == 1):
        raise TypeError(f"simplex policies need a 1-D Box action space, received {action_space!r}")
    n = int(action_space.shape[0])
    blocks = SimplexBlocks.from_space(
        spaces.Discrete(n) if task_action_space is None else task_action_space
    )
    if blocks.size != n:
        raise ValueError(
            f"task action space {task_action_space!r} has {blocks.size} surrogate entries, "
            f"but the action space {action_space!r} has {n}"
        )
    sampled = np.setdiff1d(np.arange(n), np.asarray(blocks.box, dtype=np.int64))
    if np.any(action_space.low[sampled] != 0.0) or np.any(action_space.high[sampled] != 1.0):
        raise TypeError(
            "simplex policies need the Box(0, 1) action space of saei.SurrogateProbabilityEnv "
            f"on the sampled entries, received {action_space!r}"
        )
    if joint_table and blocks.joint_size > MAX_JOINT_ACTIONS:
        raise ValueError(
            f"{task_action_space!r} has {blocks.joint_size} joint discrete actions; "
            f"SimplexCritic builds at most {MAX_JOINT_ACTIONS}"
        )
    return blocks


class SimplexCritic(BaseModel):
    """Twin (``n_critics``) critics ``Q(s, a) = joint(a) . q(s, box(a))``, exact for the surrogate.

    Takes SB3's scaled actions in ``[-1, 1]`` (as :class:`ContinuousCritic`
    does), maps the sampled entries back to ``[0, 1]``, normalises them as the
    env does (:meth:`SimplexBlocks.factors`) and takes the expectation of the
    joint action-value table under them. Linear along any segment of a simplex
    block; at a one-hot action it is that action's entry of the table.
    """

    features_extractor: BaseFeaturesExtractor

    def __init__(
        self,
        observation_space: spaces.Space[Any],
        action_space: spaces.Box,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
        n_critics: int = 2,
        share_features_extractor: bool = True,
        task_action_space: spaces.Space[Any] | None = None,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            features_extractor=features_extractor,
            normalize_images=normalize_images,
        )
        self.blocks = _blocks(action_space, task_action_space)
        self.share_features_extractor = share_features_extractor
        self.n_critics = n_critics
        width = features_dim + len(self.blocks.box)
        self.q_networks: list[nn.Module] = []
        for idx in range(n_critics):
            q_net = nn.Sequential(
                *create_mlp(width, self.blocks.joint_size, net_arch, activation_fn)
            )
            self.add_module(f"qf{idx}", q_net)
            self.q_networks.append(q_net)

    def _q(self, q_net: nn.Module, features: th.Tensor, actions: th.Tensor) -> th.Tensor:
        x = th.cat([features, actions[:, list(self.blocks.box)]], dim=1)
        joint = self.blocks.joint((actions + 1.0) / 2.0)
        table: th.Tensor = q_net(x)
        return (table * joint).sum(dim=1, keepdim=True)

    def forward(self, obs: th.Tensor, actions: th.Tensor) -> tuple[th.Tensor, ...]:
        """Each critic's ``Q(s, a)``, ``(B, 1)``; gradients reach an unshared extractor."""
        with th.set_grad_enabled(not self.share_features_extractor):
            features = self.extract_features(obs, self.features_extractor)
        return tuple(self._q(q_net, features, actions) for q_net in self.q_networks)

    def q1_forward(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """The first critic's ``Q(s, a)`` with the features held fixed (TD3's actor loss)."""
        with th.no_grad():
            features = self.extract_features(obs, self.features_extractor)
        return self._q(self.q_networks[0], features, actions)


class _EntropyBonusCritic(SimplexCritic):
    """:class:`SimplexCritic` whose ``q1_forward`` adds ``ent_coef * H``: TD3's actor objective.

    A learned coefficient lives in the ``log_ent_coef`` buffer, so that a saved model keeps
    it (:class:`SimplexEntropyTarget` learns it toward ``target_entropy``, in nats).
    """

    def __init__(
        self,
        *args: Any,
        ent_coef: float = 0.0,
        learned: bool = False,
        target_entropy_ratio: float = 0.89,
        **kwargs: Any,
    ) -> None:
        super().__init__(*args, **kwargs)
        self.ent_coef, self.learned = ent_coef, learned
        self.target_entropy = target_entropy_ratio * math.log(self.blocks.joint_size)
        if learned:
            self.register_buffer("log_ent_coef", th.tensor(math.log(ent_coef)))

    def coefficient(self) -> float:
        """The entropy coefficient now."""
        return math.exp(float(self.get_buffer("log_ent_coef"))) if self.learned else self.ent_coef

    def q1_forward(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        q = super().q1_forward(obs, actions)
        if not self.learned and self.ent_coef == 0.0:
            return q
        return q + self.coefficient() * self.blocks.entropy((actions + 1.0) / 2.0)


def _ent_coef(value: float | str) -> tuple[float, bool]:
    """``ent_coef`` as SB3's SAC spells it: a number, ``"auto"`` (learned from 1) or
    ``"auto_X"`` (learned from X); the starting value and whether it is learned."""
    start, learned = math.nan, False
    if isinstance(value, str) and (value == "auto" or value.startswith("auto_")):
        learned = True
        try:
            start = 1.0 if value == "auto" else float(value[5:])
        except ValueError:
            pass
    elif isinstance(value, int | float) and not isinstance(value, bool):
        start = float(value)
    if not (math.isfinite(start) and (start > 0 if learned else start >= 0)):
        raise ValueError(
            "ent_coef must be a finite number >= 0, 'auto' or 'auto_X' with X > 0, "
            f"received {value!r}"
        )
    return start, learned


class SimplexActor(Actor):
    """TD3's actor ending in a softmax per simplex block, a sigmoid per bit, tanh on ``Box``.

    Its output is in SB3's scaled space ``[-1, 1]``: ``2 p - 1`` on the sampled
    entries, so ``policy.unscale_action`` gives ``p`` on the simplex.
    """

    def __init__(self, *args: Any, blocks: SimplexBlocks, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.blocks = blocks
        layers = create_mlp(self.features_dim, blocks.size, self.net_arch, self.activation_fn)
        self.mu = nn.Sequential(*layers)

    def forward(self, obs: th.Tensor) -> th.Tensor:
        logits = self.mu(self.extract_features(obs, self.features_extractor))
        parts = [
            (s.start, 2.0 * th.softmax(logits[:, s], dim=1) - 1.0) for s in self.blocks.simplex
        ]
        parts += [(i, 2.0 * th.sigmoid(logits[:, i : i + 1]) - 1.0) for i in self.blocks.bernoulli]
        parts += [(i, th.tanh(logits[:, i : i + 1])) for i in self.blocks.box]
        return th.cat([part for _, part in sorted(parts, key=lambda item: item[0])], dim=1)


class SimplexTD3Policy(TD3Policy):
    """TD3 / DDPG policy: :class:`SimplexActor` and :class:`SimplexCritic` critics.

    Exploration: SB3's TD3 and DDPG take their noise from ``action_noise``, not from
    the policy, so pass :class:`SimplexFloorNoise` (the best exploration measured on
    CartPole; on MinAtar with ``ent_coef="auto_0.15"``, ``target_entropy_ratio=0.6`` and
    :class:`SimplexEntropyTarget`: docs/third_party.md). Without it only the env's
    categorical draw explores: a median greedy return of 181.6 on CartPole against the
    floor's 293.0.

    Args:
        *args: as SB3's ``TD3Policy``.
        task_action_space: the task env's action space (default ``Discrete(n)``).
        ent_coef: weight of the entropy bonus in the actor's objective (0: none), or
            ``"auto"`` / ``"auto_X"`` (as SB3's SAC: learned, from 1 or from X), which
            :class:`SimplexEntropyTarget` learns during ``learn()``.
        target_entropy_ratio: a learned ``ent_coef``'s target entropy of the actor's
            distribution over ``log`` of the number of joint discrete actions, in (0, 1].
        **kwargs: as SB3's ``TD3Policy`` (``net_arch``, ``features_extractor_class``, ...).
    """

    def __init__(
        self,
        *args: Any,
        task_action_space: spaces.Space[Any] | None = None,
        ent_coef: float | str = 0.0,
        target_entropy_ratio: float = 0.89,
        **kwargs: Any,
    ) -> None:
        _ent_coef(ent_coef)
        ratio = target_entropy_ratio
        if not (isinstance(ratio, int | float) and 0.0 < ratio <= 1.0):
            raise ValueError(f"target_entropy_ratio must be in (0, 1], received {ratio!r}")
        self.task_action_space = task_action_space
        self.ent_coef, self.target_entropy_ratio = ent_coef, float(ratio)
        super().__init__(*args, **kwargs)

    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None) -> Actor:
        kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
        blocks = _blocks(self.action_space, self.task_action_space)
        return SimplexActor(**kwargs, blocks=blocks).to(self.device)

    def make_critic(self, features_extractor: BaseFeaturesExtractor | None = None) -> Any:
        kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)
        start, learned = _ent_coef(self.ent_coef)
        return _EntropyBonusCritic(
            **kwargs,
            task_action_space=self.task_action_space,
            ent_coef=start,
            learned=learned,
            target_entropy_ratio=self.target_entropy_ratio,
        ).to(self.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(task_action_space=self.task_action_space, ent_coef=self.ent_coef)
        data.update(target_entropy_ratio=self.target_entropy_ratio)
        return data


class SimplexSACPolicy(SACPolicy):
    """SAC policy with :class:`SimplexCritic` critics (SB3's actor unchanged).

    Args:
        *args: as SB3's ``SACPolicy``.
        task_action_space: the task env's action space (default ``Discrete(n)``).
        **kwargs: as SB3's ``SACPolicy``.
    """

    def __init__(
        self, *args: Any, task_action_space: spaces.Space[Any] | None = None, **kwargs: Any
    ) -> None:
        self.task_action_space = task_action_space
        super().__init__(*args, **kwargs)

    def make_critic(self, features_extractor: BaseFeaturesExtractor | None = None) -> Any:
        kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)
        return SimplexCritic(**kwargs, task_action_space=self.task_action_space).to(self.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(task_action_space=self.task_action_space)
        return data


class SimplexEntropyTarget(BaseCallback):
    """Learns :class:`SimplexTD3Policy`'s ``ent_coef="auto"`` as SAC learns its alpha.

    After every env step from ``learning_starts`` on, one Adam step on ``log ent_coef`` with
    the loss ``log_ent_coef * (H - target)``, ``H`` the mean entropy of the actor's
    distributions (without the exploration noise) on a replay batch: the coefficient falls
    while ``H`` is above the policy's target and rises below it. The coefficient is saved
    with the model; the Adam state starts afresh with each ``learn()``.

    Args:
        learning_rate: Adam's step size (default: the model's initial learning rate).

    Example:
        >>> import saei
        >>> from stable_baselines3 import TD3
        >>> kwargs = {"ent_coef": "auto_0.5", "target_entropy_ratio": 0.3}
        >>> model = TD3(SimplexTD3Policy, saei.make("CartPole-v1"), learning_starts=10,
        ...             policy_kwargs=kwargs, seed=0)
        >>> model = model.learn(60, callback=SimplexEntropyTarget())
        >>> model.critic.coefficient() < 0.5  # near-uniform actor: above 0.3 log 2
        True
    """

    def __init__(self, learning_rate: float | None = None) -> None:
        super().__init__()
        if learning_rate is not None and not (
            isinstance(learning_rate, int | float) and learning_rate > 0
        ):
            raise ValueError(f"learning_rate must be a number > 0, received {learning_rate!r}")
        self.learning_rate = learning_rate

    def _init_callback(self) -> None:
        critic: Any = getattr(self.model, "critic", None)
        if not getattr(critic, "learned", False):
            policy = type(getattr(self.model, "policy", None)).__name__
            raise TypeError(
                "SimplexEntropyTarget learns SimplexTD3Policy's ent_coef='auto' or 'auto_X'; "
                f"this model's policy is {policy} with a fixed or no entropy coefficient"
            )
        self.log_ent_coef = critic.log_ent_coef.detach().clone().requires_grad_()
        lr = self.learning_rate or self.model.lr_schedule(1.0)
        self.optimizer = th.optim.Adam([self.log_ent_coef], lr=lr)

    def _on_step(self) -> bool:
        model: Any = self.model  # TD3 or DDPG
        if model.num_timesteps <= model.learning_starts:
            return True
        batch = model.replay_buffer.sample(model.batch_size, env=model._vec_normalize_env)
        critic = model.critic
        with th.no_grad():
            h = critic.blocks.entropy((model.actor(batch.observations) + 1.0) / 2.0).mean()
        loss = self.log_ent_coef * (h - critic.target_entropy)
        self.optimizer.zero_grad()
        loss.backward()
        self.optimizer.step()
        with th.no_grad():
            critic.log_ent_coef.copy_(self.log_ent_coef)
        self.logger.record("train/ent_coef", critic.coefficient())
        return True


class SimplexFloorNoise(ActionNoise):
    """Mix each simplex block with the uniform distribution, ``eps`` annealed linearly.

    SB3 adds the noise to the scaled action and clips it to ``[-1, 1]``; the
    env's ``"sum"`` normalisation then turns ``p + delta`` into
    ``(1 - eps) p + eps / n`` with ``delta = eps / (n (1 - eps))``, exactly
    while ``p + delta <= 1`` (where the clip at 1 bites, a little more mass
    moves to the other actions). ``Box`` entries get no noise.

    Args:
        action_space: the surrogate env's action space.
        eps_start: ``eps`` at the first call.
        eps_end: ``eps`` from ``steps`` calls on.
        steps: calls (env steps) over which ``eps`` falls linearly.
        task_action_space: as in :class:`SimplexTD3Policy`.

    Example:
        >>> noise = SimplexFloorNoise(spaces.Box(0, 1, (4,)), 0.5, 0.1, steps=2)
        >>> p = np.array([0.7, 0.3, 0.0, 0.0])
        >>> x = p + noise() / 2  # the scaled noise 2 delta is delta on [0, 1]
        >>> (x / x.sum()).tolist(), round(noise.eps, 2)  # 0.5 p + 0.5 / 4
        ([0.475, 0.275, 0.125, 0.125], 0.3)
    """

    def __init__(
        self,
        action_space: spaces.Space[Any],
        eps_start: float = 1.0,
        eps_end: float = 0.05,
        steps: int = 10_000,
        task_action_space: spaces.Space[Any] | None = None,
    ) -> None:
        super().__init__()
        for name, eps in (("eps_start", eps_start), ("eps_end", eps_end)):
            if not (isinstance(eps, int | float) and 0.0 <= eps <= 1.0):
                raise ValueError(f"{name} must be in [0, 1], received {eps!r}")
        if not (isinstance(steps, int) and steps >= 1):
            raise ValueError(f"steps must be a positive int, received {steps!r}")
        self.blocks = _blocks(action_space, task_action_space, joint_table=False)
        self.eps_start, self.eps_end, self.steps = float(eps_start), float(eps_end), steps
        self.calls = 0

    @property
    def eps(self) -> float:
        """The mixture weight of the next call."""
        frac = min(self.calls / self.steps, 1.0)
        return self.eps_start + frac * (self.eps_end - self.eps_start)

    def __call__(self) -> NDArray[np.float32]:
        eps = self.eps
        self.calls += 1
        noise = np.zeros(self.blocks.size, np.float32)
        for s in self.blocks.simplex:
            n = s.stop - s.start
            delta = 1.0 if eps >= 1.0 else min(eps / (n * (1.0 - eps)), 1.0)
            noise[s] = 2.0 * delta  # scaled space: p in [0, 1] is 2 p - 1
        return noise
