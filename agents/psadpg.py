"""PSADPG: probability surrogate action deterministic policy gradient.

Wang & Jing, Algorithm 1: DDPG where the action is the probability vector p
emitted by a softmax actor. The agent acts only through
``saei.SurrogateProbabilityEnv``, which samples the task action from p; the
agent explores by mixing p with the uniform distribution,
p' = (1 - eps) p + eps / n (so the env's hidden sampling draws a uniform action
with probability eps), and stores the one-hot of the action the env actually
sampled (read from ``info["task_action"]``), as the paper does.

``store="interpolated"`` is DA-AC's interpolated critic learning (ICL; He,
Mahmood & White, "Distributions as Actions", ICLR 2026, arXiv 2506.16608):
each transition keeps both the probability vector p the env sampled from
(``info["action_probs"]``, the distribution parameters U_t acted with) and the
one-hot of the sampled action (U_{A_t}, the parameters of the deterministic
distribution at A_t); every critic update trains Q on the point
``w * p + (1 - w) * onehot(a)`` with ``w ~ U[0, 1]`` drawn afresh for each
sampled transition (from the seed's own generator, saved in checkpoints),
against the usual target ``r + gamma * Q'(s', mu'(s'))``. The actor update is
unchanged. Unlike DA-AC this keeps PSADPG's single critic, actor target
network and hard target copies (DA-AC is built on TD3: twin critics, delayed
actor updates, target smoothing, no actor target).

Corrections to the paper, also noted in ``docs/results.md``:

- the target bootstraps through truncation and stops only at termination,
  ``y = r + gamma**k * (1 - terminated) * Q'(s', mu'(s'))``; Algorithm 1 has no
  done handling at all;
- the paper's ``concat`` critic, read literally, is linear in p with a
  state-independent slope (see :mod:`agents.networks`), so ``concat`` (the
  default) has a nonlinearity after the merge; ``expected``, Q(s, p) = p . q(s),
  is the alternative.

On frames the actor reads the critic's conv encoder with gradients stopped
(DrQ, SAC-AE) instead of a conv torso of its own.

Options beyond the paper (``agents.config.PSADPGConfig``), each off by default:
``critic="expected"`` (the critic exact for the interface, Q(s, p) = p . q(s),
so the target is ``r + gamma**k (1 - terminated) mu'(s') . q'(s')``),
``twin_critics`` (two heads, the target takes their minimum) and ``ent_coef``
(an entropy floor: ``alpha * H(mu(s))`` in the actor's objective and the soft
value in the target, alpha fixed or learned per seed). Each episode's row of
``metrics.csv`` reports the mean entropy of mu(s) in nats (``policy_entropy``)
and the fraction of its steps where max mu(s) > 0.99 (``near_greedy_frac``).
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
from agents.descent import submodule_params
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


class LogAlpha(torch.nn.Module):
    """The entropy coefficient of each seed in log space, ``(K, 1)``, from alpha = 1."""

    def __init__(self, k: int) -> None:
        super().__init__()
        self.value = torch.nn.Parameter(torch.zeros(k, 1))


class PSADPG(Agent):
    """PSADPG agents, one per seed: a softmax actor mu(s) and a critic Q(s, p).

    Args: as :class:`agents.base.Agent`, with a :class:`~agents.config.PSADPGConfig`.

    Example:
        >>> from agents.config import PSADPGConfig
        >>> env = gym.make("Acrobot-v1")
        >>> agent = PSADPG(PSADPGConfig(), [0, 1], env.observation_space, 3)
        >>> obs = np.stack([env.reset(seed=s)[0] for s in (0, 1)])
        >>> p = agent.act(obs, eps=1.0)  # eps = 1: uniform
        >>> p.shape, [round(float(x), 4) for x in p[0]]
        ((2, 3), [0.3333, 0.3333, 0.3333])
        >>> agent.stored_action(np.array([2, 0]), None).tolist()
        [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]
        >>> icl = PSADPG(PSADPGConfig(store="interpolated"), [0], env.observation_space, 3)
        >>> icl.stored_action_shape(), icl.stored_action(np.array([1]), p[:1]).round(2)
        ((6,), array([[0.  , 1.  , 0.  , 0.33, 0.33, 0.33]], dtype=float32))
    """

    algo = "psadpg"
    surrogate = True
    episode_stats = ("policy_entropy", "near_greedy_frac")

    cfg: PSADPGConfig

    def build(self) -> None:
        """The networks, their targets and optimisers."""
        cfg, obs_space = self.cfg, self.obs_space
        build = TwinCritic if cfg.twin_critics else make_critic
        self.critic = build(
            cfg.critic, self.generators(1), obs_space, cfg.hidden, self.n_actions
        ).to(self.device)
        activation = "relu" if self.critic.encoder.image else "tanh"
        self.actor = Actor(
            self.generators(0), self.critic.encoder.out_dim, cfg.hidden, self.n_actions, activation
        ).to(self.device)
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
        self._eye = np.eye(self.n_actions, dtype=np.float32)
        self.fixed_alpha = cfg.alpha()
        self.target_entropy = cfg.target_entropy_ratio * float(np.log(self.n_actions))
        if self.fixed_alpha is None:
            self.log_alpha = LogAlpha(self.k).to(self.device)
            self.modules["log_alpha"] = self.log_alpha
            self.optimizers["alpha"] = torch.optim.Adam(self.log_alpha.parameters(), lr=cfg.lr)
        self._stats: dict[str, np.ndarray] = {}

    def alpha(self) -> torch.Tensor:
        """Each seed's entropy coefficient, ``(K, 1)`` (a constant, or the learned one)."""
        if self.fixed_alpha is not None:
            return torch.full((self.k, 1), self.fixed_alpha, device=self.device)
        return self.log_alpha.value.detach().exp()

    def probs(self, obs: torch.Tensor) -> torch.Tensor:
        """mu(s) for observations ``(K, B, ...)``, shape ``(K, B, n)``.

        Example:
            >>> from agents.config import PSADPGConfig
            >>> agent = PSADPG(PSADPGConfig(), [0], gym.make("CartPole-v1").observation_space, 2)
            >>> round(float(agent.probs(torch.zeros(1, 1, 4)).sum()), 6)
            1.0
        """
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
        """One-hot of each seed's sampled task action, its probs, or both (``store``).

        ``task_actions`` are what the task envs received (``info["task_action"]``);
        ``probs`` the probability vectors they were sampled from
        (``info["action_probs"]``). ``interpolated`` stores ``[onehot, probs]``.
        """
        if self.cfg.store == "probs":
            return np.asarray(probs, dtype=np.float32)
        onehot: np.ndarray = self._eye[task_actions - self.action_start]
        if self.cfg.store == "onehot":
            return onehot
        both: np.ndarray = np.concatenate([onehot, np.asarray(probs, np.float32)], axis=-1)
        return both

    def critic_input(self, stored: torch.Tensor) -> torch.Tensor:
        """The critic's action input for stored actions ``(K, B, width)``.

        ``onehot`` / ``probs``: the stored vector itself. ``interpolated``
        (ICL): ``w * p + (1 - w) * onehot`` with one ``w ~ U[0, 1]`` per
        transition, drawn from each seed's own generator.

        Example:
            >>> from agents.config import PSADPGConfig
            >>> space = gym.make("CartPole-v1").observation_space
            >>> agent = PSADPG(PSADPGConfig(store="interpolated"), [0], space, 2)
            >>> stored = torch.tensor([[[1.0, 0.0, 0.2, 0.8]]])
            >>> x = agent.critic_input(stored)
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
        """The critic's action input, :meth:`critic_input` (ICL's weights come from NumPy)."""
        return (self.critic_input(batch.action),)

    def learn(self, batch: Batch, *inputs: torch.Tensor) -> dict[str, torch.Tensor]:
        """Critic step on the TD target, a deterministic policy-gradient actor step, then alpha.

        ``inputs`` is :meth:`learn_inputs`'s critic action input.
        """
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

        def td(params: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
            features = functional_call(
                encoder, submodule_params(params, critic, encoder), batch.obs
            )
            # tie_weights=False: torch restores an aliased submodule (the encoder, also
            # critic.q.encoder) with the swapped-in tensors otherwise; the alias needs no tying.
            q = functional_call(critic, params, (features, critic_action), tie_weights=False)
            loss = (
                td_loss(q, target.expand_as(q), huber).sum(0) if twin else td_loss(q, target, huber)
            )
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

        def surrogate_action(obs: Any) -> np.ndarray:
            p = self.probs(self.obs_tensor(np.asarray(obs)[None]))[0, 0]
            out: np.ndarray = p.cpu().numpy().astype(np.float64)
            return out

        return surrogate_action


__all__ = ["PSADPG"]
