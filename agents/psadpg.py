"""PSADPG: probability surrogate action deterministic policy gradient.

Wang & Jing, Algorithm 1: DDPG where the action is the probability vector p of a softmax
actor, acting only through ``saei.SurrogateProbabilityEnv``, which samples the task action
from p. The agent explores with p' = (1 - eps) p + eps / n and stores the one-hot of the
action the env sampled (``info["task_action"]``). Corrections to the paper
(``docs/results.md``): the target ``y = r + gamma**k * (1 - terminated) * Q'(s', mu'(s'))``
stops only at termination, and the default ``concat`` critic has a nonlinearity after the
merge (:mod:`agents.networks`). The options beyond the paper (ICL, the ``expected`` and
twin critics, the entropy floor) are :class:`~agents.config.PSADPGConfig`'s, each off by
default.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch.func import functional_call

import saei
from agents.base import Agent, td_loss
from agents.config import PSADPGConfig
from agents.networks import Actor, TwinCritic, make_critic, update_target
from agents.replay import Batch
from agents.schedules import epsilon_mix

#: A policy is "near greedy" in a state where its largest probability exceeds this.
NEAR_GREEDY = 0.99
#: Below every positive float32: log(max(p, TINY)) is finite and log(p) wherever p > 0.
TINY = np.finfo(np.float64).tiny


def entropy(probs: torch.Tensor) -> torch.Tensor:
    """Entropy in nats of probability vectors along the last axis.

    Example:
        >>> [round(abs(float(h)), 4) for h in entropy(torch.tensor([[0.5, 0.5], [1.0, 0.0]]))]
        [0.6931, 0.0]
    """
    return -(probs * torch.log(probs.clamp(min=1e-12))).sum(-1)


class PSADPG(Agent):
    """PSADPG agents, one per seed: a softmax actor mu(s) and a critic Q(s, p).

    Args: as :class:`agents.base.Agent`, with a :class:`~agents.config.PSADPGConfig`.

    Example:
        >>> from agents.config import PSADPGConfig
        >>> agent = PSADPG(PSADPGConfig(), [0, 1], gym.spaces.Box(-1, 1, (6,)), 3)
        >>> p = agent.act(np.zeros((2, 6), np.float32), eps=1.0)  # eps = 1: uniform
        >>> p.shape, [round(float(x), 4) for x in p[0]]
        ((2, 3), [0.3333, 0.3333, 0.3333])
        >>> agent.stored_action(np.array([2, 0]), None).tolist()
        [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]
    """

    algo = "psadpg"
    surrogate = True
    episode_stats = ("policy_entropy", "near_greedy_frac")

    cfg: PSADPGConfig

    def build(self) -> None:
        cfg, n = self.cfg, self.n_actions
        critic = TwinCritic if cfg.twin_critics else make_critic
        self.critic = critic(cfg.critic, self.generators(1), self.obs_space, cfg.hidden, n)
        enc = self.critic.encoder
        self.actor = Actor(self.generators(0), enc.out_dim, cfg.hidden, n, enc.activation)
        self.critic.to(self.device)
        self.actor.to(self.device)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_opt = self.make_optimizer(self.actor, cfg.actor_lr)
        self.critic_opt = self.make_optimizer(self.critic)
        self.modules = {
            "actor": self.actor,
            "critic": self.critic,
            "actor_target": self.actor_target,
            "critic_target": self.critic_target,
        }
        self.optimizers = {"actor": self.actor_opt, "critic": self.critic_opt}
        self._eye = np.eye(n, dtype=np.float32)
        self.fixed_alpha = cfg.alpha()
        self.target_entropy = cfg.target_entropy_ratio * float(np.log(n))
        if self.fixed_alpha is None:  # each seed's log alpha, (K, 1), from alpha = 1
            zeros = torch.zeros(self.k, 1, device=self.device)
            self.log_alpha = self.modules["log_alpha"] = torch.nn.ParameterDict({"value": zeros})
            self.optimizers["alpha"] = torch.optim.Adam(self.log_alpha.parameters(), lr=cfg.lr)
        self._stats: dict[str, np.ndarray] = {}

    def alpha(self) -> torch.Tensor:
        """Each seed's entropy coefficient, ``(K, 1)`` (a constant, or the learned one)."""
        if self.fixed_alpha is not None:
            return torch.full((self.k, 1), self.fixed_alpha, device=self.device)
        return torch.exp(self.log_alpha["value"].detach())

    def probs(self, obs: torch.Tensor) -> torch.Tensor:
        """mu(s) for observations ``(K, B, ...)``, shape ``(K, B, n)``, without gradients."""
        with torch.no_grad():
            p: torch.Tensor = self.actor(self.critic.encoder(obs))
        return p

    def act(self, obs: np.ndarray, eps: float) -> np.ndarray:
        """The surrogate actions p' = (1 - eps) mu(s) + eps / n, ``(K, n)`` float32."""
        p = self.probs(self.obs_tensor(obs))[:, 0].cpu().numpy().astype(np.float64)
        h = -(p * np.log(np.maximum(p, TINY))).sum(-1)  # an entry p = 0 adds 0
        self._stats = {"policy_entropy": h, "near_greedy_frac": p.max(-1) > NEAR_GREEDY}
        mixed: np.ndarray = epsilon_mix(p, eps).astype(np.float32)
        return mixed

    def act_stats(self) -> dict[str, np.ndarray]:
        """mu(s)'s entropy (nats) and whether max mu(s) > :data:`NEAR_GREEDY`, per seed."""
        return self._stats

    def stored_action_shape(self) -> tuple[int, ...]:
        """``(n,)``; ``(2n,)`` with ``store="interpolated"`` (one-hot, then probs)."""
        n = self.n_actions
        return (2 * n,) if self.cfg.store == "interpolated" else (n,)

    def stored_action(self, task_actions: np.ndarray, probs: np.ndarray | None) -> np.ndarray:
        """The one-hot of each seed's task action, the probs it was sampled from, or both."""
        if self.cfg.store == "probs":
            return np.asarray(probs, dtype=np.float32)
        onehot: np.ndarray = self._eye[task_actions - self.action_start]
        if self.cfg.store == "onehot":
            return onehot
        return np.concatenate([onehot, np.asarray(probs, np.float32)], axis=-1)

    def critic_input(self, stored: torch.Tensor) -> torch.Tensor:
        """The critic's action input: the stored ``(K, B, width)`` vector itself, or ICL's.

        ``interpolated`` (ICL): ``w * p + (1 - w) * onehot``, one ``w ~ U[0, 1]`` per
        transition from each seed's own generator.

        Example:
            >>> from agents.config import PSADPGConfig
            >>> icl = PSADPG(PSADPGConfig(store="interpolated"), [0], gym.spaces.Box(0, 1, (4,)), 2)
            >>> x = icl.critic_input(torch.tensor([[[1.0, 0.0, 0.2, 0.8]]]))
            >>> w = 1.0 - float(x[0, 0, 0] - 0.2) / 0.8  # x0 = w * 0.2 + (1 - w) * 1
            >>> 0.0 <= w <= 1.0, round(float(x.sum()), 6)
            (True, 1.0)
        """
        if self.cfg.store != "interpolated":
            return stored
        n = self.n_actions
        onehot, probs = stored[..., :n], stored[..., n:]
        k, b = stored.shape[:2]
        w = np.stack([rng.random(b, dtype=np.float32) for rng in self.rngs])
        weight = torch.from_numpy(w).to(stored.device).view(k, b, 1)
        return torch.lerp(onehot, probs, weight)

    def learn_inputs(self, batch: Batch) -> tuple[torch.Tensor, ...]:
        """:meth:`critic_input` (ICL's weights come from NumPy, outside a compiled graph)."""
        return (self.critic_input(batch.action),)

    def learn(self, batch: Batch, *inputs: torch.Tensor) -> dict[str, torch.Tensor]:
        """Critic step on the TD target, a deterministic policy-gradient actor step, then alpha."""
        (critic_action,) = inputs
        twin, bonus = self.cfg.twin_critics, self.fixed_alpha != 0.0
        huber = self.cfg.loss == "huber"
        alpha = self.alpha()
        f_next = self.critic_target.encoder(batch.next_obs)
        p_next = self.actor_target(f_next)
        q_next = self.critic_target(f_next, p_next)
        q_next = q_next.min(0).values if twin else q_next
        if bonus:  # the soft value (see agents.config.PSADPGConfig)
            q_next = q_next + alpha * entropy(p_next)
        target = batch.reward + batch.discount * (1.0 - batch.terminated) * q_next
        critic, encoder = self.critic, self.critic.encoder
        prefix = next(name for name, m in critic.named_modules() if m is encoder) + "."

        def td(params: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
            enc = {name[len(prefix) :]: p for name, p in params.items() if name.startswith(prefix)}
            features = functional_call(encoder, enc, batch.obs)
            # tie_weights=False: torch restores an aliased submodule (the encoder, also
            # critic.q.encoder) with the swapped-in tensors otherwise; the alias needs no tying.
            q = functional_call(critic, params, (features, critic_action), tie_weights=False)
            loss = td_loss(q, target.expand_as(q), huber)  # (2, K) for twin critics
            loss = loss.sum(0) if twin else loss
            return loss.sum(), loss

        loss = self.descend(self.critic_opt, critic, td)

        # grad_theta J = E[ dQ/dp |_{p = mu(s)} dmu/dtheta ]: the critic (its
        # encoder included, as just updated) is held fixed, only the actor moves.
        features = encoder(batch.obs)

        def policy(params: dict[str, torch.Tensor]) -> tuple[torch.Tensor, list[torch.Tensor]]:
            p = functional_call(self.actor, params, features)
            q_pi = critic(features, p)
            actor_loss = -(q_pi[0] if twin else q_pi).mean(-1)
            if not bonus:
                return actor_loss.sum(), [actor_loss]
            h = entropy(p)
            actor_loss = actor_loss - (alpha * h).mean(-1)
            return actor_loss.sum(), [actor_loss, h]

        actor_loss, *h = self.descend(self.actor_opt, self.actor, policy)
        out = {"loss": loss, "actor_loss": actor_loss}
        if self.fixed_alpha is None:  # SAC's rule: alpha falls while H(mu) is above the target
            gap = h[0].mean(-1, keepdim=True) - self.target_entropy

            def entropy_gap(params: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
                alpha_loss = (params["value"] * gap).sum()
                return alpha_loss, alpha_loss

            self.descend(self.optimizers["alpha"], self.log_alpha, entropy_gap)
            out["alpha"] = self.alpha().squeeze(-1)
        return out

    def sync_target(self) -> None:
        """Hard (tau = 1, the paper's) or soft update of both target networks."""
        update_target(self.actor_target, self.actor, self.cfg.tau)
        update_target(self.critic_target, self.critic, self.cfg.tau)

    def wrap_env(self, env: gym.Env[Any, Any], sampling: str = "sample") -> gym.Env[Any, Any]:
        """PSADPG acts through the surrogate interface (``sampling`` as in saei)."""
        return saei.SurrogateProbabilityEnv(env, sampling=sampling)  # type: ignore[arg-type]

    def eval_policy(self, mode: str = "greedy", seed: int | None = None) -> Callable[[Any], Any]:
        """Seed 0's mu(s): the surrogate env of :meth:`wrap_env` does the sampling (or argmax)."""
        return lambda obs: (
            self.probs(self.obs_tensor(np.asarray(obs)[None]))[0, 0].double().cpu().numpy()
        )
