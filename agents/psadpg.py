"""PSADPG: probability surrogate action deterministic policy gradient.

Wang & Jing, Algorithm 1: DDPG where the action is the probability vector p
emitted by a softmax actor. The agent acts only through
``saei.SurrogateProbabilityEnv``, which samples the task action from p; the
agent explores by mixing p with the uniform distribution,
p' = (1 - eps) p + eps / n (so the env's hidden sampling draws a uniform action
with probability eps), and stores the one-hot of the action the env actually
sampled (read from ``info["task_action"]``), as the paper does.

Corrections to the paper, also noted in ``docs/results.md``:

- the target bootstraps through truncation and stops only at termination,
  ``y = r + gamma**k * (1 - terminated) * Q'(s', mu'(s'))``; Algorithm 1 has no
  done handling at all;
- the paper's ``concat`` critic, read literally, is linear in p with a
  state-independent slope (see :mod:`agents.networks`), so ``concat`` (the
  default) has a nonlinearity after the merge; ``expected``, Q(s, p) = p . q(s),
  is the alternative.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch.nn import functional as F

import saei
from agents import fastmlp
from agents.base import Agent
from agents.config import PSADPGConfig
from agents.networks import (
    Actor,
    ConcatCritic,
    MLPTorso,
    NumpyMLPHead,
    hard_update,
    make_critic,
    make_torso,
)
from agents.replay import Batch


class PSADPG(Agent):
    """PSADPG agent: a softmax actor mu(s) and a critic Q(s, p).

    Args:
        cfg: a :class:`~agents.config.PSADPGConfig`.
        obs_space: the observation space.
        n_actions: number of task actions.
        action_start: the task space's ``start`` (``info["task_action"] - start``
            is the index of the one-hot).

    Example:
        >>> import gymnasium as gym
        >>> from agents.config import PSADPGConfig
        >>> env = gym.make("Acrobot-v1")
        >>> agent = PSADPG(PSADPGConfig(), env.observation_space, 3)
        >>> obs, _ = env.reset(seed=0)
        >>> p = agent.act(obs, eps=1.0)  # eps = 1: uniform
        >>> [round(float(x), 4) for x in p]
        [0.3333, 0.3333, 0.3333]
        >>> agent.stored_action(p, {"task_action": 2}).tolist()
        [0.0, 0.0, 1.0]
    """

    algo = "psadpg"
    action_dtype = np.float32

    def __init__(
        self,
        cfg: PSADPGConfig,
        obs_space: gym.Space[Any],
        n_actions: int,
        action_start: int = 0,
    ) -> None:
        super().__init__(cfg, obs_space, n_actions, action_start)
        self.cfg: PSADPGConfig = cfg
        self.action_shape = (self.n_actions,)
        self.actor = self.seeded_init(
            cfg.seed, lambda: Actor(make_torso(obs_space, cfg.hidden), self.n_actions)
        )
        self.critic = self.seeded_init(
            cfg.seed + 1, lambda: make_critic(cfg.critic, obs_space, self.n_actions, cfg.hidden)
        )
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.fast = cfg.fast and fastmlp.supports(self.actor) and fastmlp.supports(self.critic)
        self.actor_opt: Any
        self.critic_opt: Any
        if self.fast:
            self._setup_fast(cfg)
        else:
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
        self._fast = (
            NumpyMLPHead(self.actor.torso.fc, self.actor.head)
            if isinstance(self.actor.torso, MLPTorso)
            else None
        )
        self._huber = cfg.loss == "huber"

    def _setup_fast(self, cfg: PSADPGConfig) -> None:
        fm = fastmlp
        self.fp_actor, self.fp_actor_t = fm.FlatParams(self.actor), fm.FlatParams(self.actor_target)
        self.fp_critic = fm.FlatParams(self.critic)
        self.fp_critic_t = fm.FlatParams(self.critic_target)
        a, at = self.actor, self.actor_target
        self.np_actor = fm.TwoLayer(a.torso.fc, a.head, self.fp_actor)
        self.np_actor_t = fm.TwoLayer(at.torso.fc, at.head, self.fp_actor_t)
        c, ct = self.critic, self.critic_target
        self.np_critic: Any
        self.np_critic_t: Any
        if isinstance(c, ConcatCritic):
            assert isinstance(ct, ConcatCritic)
            self.np_critic = fm.ConcatNet(c, self.fp_critic)
            self.np_critic_t = fm.ConcatNet(ct, self.fp_critic_t)
        else:
            assert not isinstance(ct, ConcatCritic)
            self.np_critic = fm.TwoLayer(c.q.torso.fc, c.q.head, self.fp_critic)
            self.np_critic_t = fm.TwoLayer(ct.q.torso.fc, ct.q.head, self.fp_critic_t)
        actor_lr = cfg.actor_lr or cfg.lr
        self.actor_opt = fm.NumpyAdam(self.fp_actor.np, actor_lr, grad_clip=cfg.grad_clip)
        self.critic_opt = fm.NumpyAdam(self.fp_critic.np, cfg.lr, grad_clip=cfg.grad_clip)

    def _fast_update(self, batch: Batch) -> tuple[float, float | None]:
        fm = fastmlp
        obs, nxt, action = batch.obs.numpy(), batch.next_obs.numpy(), batch.action.numpy()
        concat = isinstance(self.np_critic, fm.ConcatNet)
        p_next = fm.softmax(self.np_actor_t.forward(nxt)[1])
        if concat:
            v_next = self.np_critic_t.forward(nxt, p_next)[1]
        else:
            v_next = (self.np_critic_t.forward(nxt)[1] * p_next).sum(axis=1)
        target = (
            batch.reward.numpy()
            + batch.discount.numpy() * (1.0 - batch.terminated.numpy()) * v_next
        )
        if concat:
            cache, q = self.np_critic.forward(obs, action)
            loss, grad = fm.loss_and_grad(q, target, self._huber)
            self.np_critic.backward_params(obs, cache, grad)
        else:
            h, qs = self.np_critic.forward(obs)
            loss, grad = fm.loss_and_grad((qs * action).sum(axis=1), target, self._huber)
            self.np_critic.backward(obs, h, grad[:, None] * action)
        self.critic_opt.step(self.fp_critic.grad)

        n = obs.shape[0]
        ha, logits = self.np_actor.forward(obs)
        p = fm.softmax(logits)
        if concat:
            cache, q_pi = self.np_critic.forward(obs, p)
            dp = self.np_critic.grad_p(cache, np.full(n, -1.0 / n, dtype=np.float32))
            actor_loss = -float(q_pi.mean())
        else:
            qs = self.np_critic.forward(obs)[1]
            dp = qs * np.float32(-1.0 / n)
            actor_loss = -float((qs * p).sum(axis=1).mean())
        dlogits = p * (dp - (p * dp).sum(axis=1, keepdims=True))
        self.np_actor.backward(obs, ha, dlogits)
        self.actor_opt.step(self.fp_actor.grad)
        return loss, actor_loss

    def wrap_env(self, task_env: gym.Env[Any, Any]) -> gym.Env[Any, Any]:
        """PSADPG acts through the surrogate interface."""
        return saei.SurrogateProbabilityEnv(task_env)

    def probs(self, obs: np.ndarray) -> np.ndarray:
        """The actor's probability vector mu(s) for one observation (float64).

        Example:
            >>> import gymnasium as gym
            >>> from agents.config import PSADPGConfig
            >>> agent = PSADPG(PSADPGConfig(), gym.make("CartPole-v1").observation_space, 2)
            >>> round(float(agent.probs(np.zeros(4, np.float32)).sum()), 6)
            1.0
        """
        if self._fast is not None:
            z = self._fast(obs).astype(np.float64)
        else:
            with torch.inference_mode():
                z = self.actor.logits(self.obs_tensor(obs))[0].double().numpy()
        z = np.exp(z - z.max())
        p: np.ndarray = z / z.sum()
        return p

    def act(self, obs: np.ndarray, eps: float) -> np.ndarray:
        """The surrogate action p' = (1 - eps) mu(s) + eps / n, as float32."""
        p = self.probs(obs)
        mixed: np.ndarray = (p * (1.0 - eps) + eps / self.n_actions).astype(np.float32)
        return mixed

    def stored_action(self, action: Any, info: dict[str, Any]) -> np.ndarray:
        """One-hot of ``info["task_action"]`` (``store="onehot"``) or the sampled probs."""
        if self.cfg.store == "onehot":
            stored: np.ndarray = self._eye[int(info["task_action"]) - self.action_start]
            return stored
        return np.asarray(info["action_probs"], dtype=np.float32)

    def update(self, batch: Batch) -> tuple[float, float | None]:
        """Critic step on the TD target, then a deterministic policy-gradient actor step."""
        if self.fast:
            return self._fast_update(batch)
        with torch.no_grad():
            q_next = self.critic_target(batch.next_obs, self.actor_target(batch.next_obs))
            target = batch.reward + batch.discount * (1.0 - batch.terminated) * q_next
        q = self.critic(batch.obs, batch.action)
        loss = F.smooth_l1_loss(q, target) if self._huber else F.mse_loss(q, target)
        self.critic_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.clip(self.critic)
        self.critic_opt.step()

        # grad_theta J = E[ dQ/dp |_{p = mu(s)} dmu/dtheta ]; the critic is held fixed.
        actor_loss = -self.critic.actor_objective(batch.obs, self.actor(batch.obs)).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.clip(self.actor)
        self.actor_opt.step()
        return loss.item(), actor_loss.item()

    def sync_target(self) -> None:
        """Hard (tau = 1, the paper's) or soft update of both target networks."""
        if self.fast and self.cfg.tau >= 1.0:
            np.copyto(self.fp_actor_t.np, self.fp_actor.np)
            np.copyto(self.fp_critic_t.np, self.fp_critic.np)
            return
        hard_update(self.actor_target, self.actor, self.cfg.tau)
        hard_update(self.critic_target, self.critic, self.cfg.tau)

    def task_policy(self, mode: str = "greedy", seed: int | None = None) -> Callable[[Any], int]:
        """phi . mu via ``saei.TaskPolicy``: sample from mu(s), or take its argmax."""
        policy = saei.TaskPolicy(self.probs, mode=mode, seed=seed)
        start = self.action_start

        def task_action(obs: Any) -> int:
            return int(policy(obs)) + start

        return task_action


__all__ = ["PSADPG"]
