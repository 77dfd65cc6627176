"""DQN baseline (optionally Double-DQN and dueling) with PSADPG's torso and defaults."""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch.nn import functional as F

from agents import fastmlp
from agents.base import Agent
from agents.config import DQNConfig
from agents.networks import MLPTorso, NumpyMLPHead, QNetwork, hard_update, make_torso
from agents.replay import Batch


class DQN(Agent):
    """DQN on the task env: epsilon-greedy on q(s), Huber loss, hard target copies.

    Args:
        cfg: a :class:`~agents.config.DQNConfig`.
        obs_space: the observation space.
        n_actions: number of task actions.
        action_start: the task space's ``start``.

    Example:
        >>> import gymnasium as gym
        >>> from agents.config import DQNConfig
        >>> env = gym.make("Acrobot-v1")
        >>> agent = DQN(DQNConfig(), env.observation_space, 3)
        >>> obs, _ = env.reset(seed=0)
        >>> agent.act(obs, eps=0.0) in (0, 1, 2)
        True
    """

    algo = "dqn"
    action_dtype = np.int64

    def __init__(
        self, cfg: DQNConfig, obs_space: gym.Space[Any], n_actions: int, action_start: int = 0
    ) -> None:
        super().__init__(cfg, obs_space, n_actions, action_start)
        self.cfg: DQNConfig = cfg
        self.q = self.seeded_init(
            cfg.seed,
            lambda: QNetwork(make_torso(obs_space, cfg.hidden), self.n_actions, cfg.dueling),
        )
        self.q_target = copy.deepcopy(self.q).requires_grad_(False)
        self.fast = cfg.fast and fastmlp.supports(self.q)
        self.opt: Any
        if self.fast:
            self.fp, self.fp_target = fastmlp.FlatParams(self.q), fastmlp.FlatParams(self.q_target)
            self.net = fastmlp.TwoLayer(self.q.torso.fc, self.q.head, self.fp)
            qt = self.q_target
            self.net_target = fastmlp.TwoLayer(qt.torso.fc, qt.head, self.fp_target)
            self.opt = fastmlp.NumpyAdam(self.fp.np, cfg.lr, grad_clip=cfg.grad_clip)
        else:
            self.opt = self.make_optimizer(self.q)
        self.modules = {"q": self.q, "q_target": self.q_target}
        self.optimizers = {"q": self.opt}
        self._fast = (
            NumpyMLPHead(self.q.torso.fc, self.q.head)
            if isinstance(self.q.torso, MLPTorso) and not cfg.dueling
            else None
        )
        self._huber = cfg.loss == "huber"

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """q(s) for one observation.

        Example:
            >>> import gymnasium as gym
            >>> from agents.config import DQNConfig
            >>> agent = DQN(DQNConfig(), gym.make("CartPole-v1").observation_space, 2)
            >>> agent.q_values(np.zeros(4, np.float32)).shape
            (2,)
        """
        if self._fast is not None:
            return self._fast(obs)
        with torch.inference_mode():
            q: np.ndarray = self.q(self.obs_tensor(obs))[0].numpy()
        return q

    def act(self, obs: np.ndarray, eps: float) -> int:
        """Epsilon-greedy task action (the network is skipped on random steps)."""
        if eps > 0.0 and self.rng.random() < eps:
            return int(self.rng.integers(self.n_actions)) + self.action_start
        return int(self.q_values(obs).argmax()) + self.action_start

    def stored_action(self, action: Any, info: dict[str, Any]) -> int:
        """The action index."""
        return int(action) - self.action_start

    def update(self, batch: Batch) -> tuple[float, float | None]:
        """One TD step: y = r + gamma**k (1 - terminated) max_a q'(s', a) (or Double-DQN)."""
        if self.fast:
            return self._fast_update(batch)
        with torch.no_grad():
            if self.cfg.double:
                best = self.q(batch.next_obs).argmax(dim=1, keepdim=True)
                q_next = self.q_target(batch.next_obs).gather(1, best).squeeze(1)
            else:
                q_next = self.q_target(batch.next_obs).max(dim=1).values
            target = batch.reward + batch.discount * (1.0 - batch.terminated) * q_next
        q = self.q(batch.obs).gather(1, batch.action.unsqueeze(1)).squeeze(1)
        loss = F.smooth_l1_loss(q, target) if self._huber else F.mse_loss(q, target)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.clip(self.q)
        self.opt.step()
        return loss.item(), None

    def _fast_update(self, batch: Batch) -> tuple[float, float | None]:
        obs, nxt = batch.obs.numpy(), batch.next_obs.numpy()
        action = batch.action.numpy()
        rows = np.arange(action.shape[0])
        _, q_next = self.net_target.forward(nxt)
        if self.cfg.double:
            _, q_online = self.net.forward(nxt)
            v_next = q_next[rows, q_online.argmax(axis=1)]
        else:
            v_next = q_next.max(axis=1)
        target = (
            batch.reward.numpy()
            + batch.discount.numpy() * (1.0 - batch.terminated.numpy()) * v_next
        )
        h, q = self.net.forward(obs)
        loss, grad = fastmlp.loss_and_grad(q[rows, action], target, self._huber)
        dout = np.zeros_like(q)
        dout[rows, action] = grad
        self.net.backward(obs, h, dout)
        self.opt.step(self.fp.grad)
        return loss, None

    def sync_target(self) -> None:
        """Hard (tau = 1) or soft target update."""
        if self.fast and self.cfg.tau >= 1.0:
            np.copyto(self.fp_target.np, self.fp.np)
            return
        hard_update(self.q_target, self.q, self.cfg.tau)

    def task_policy(self, mode: str = "greedy", seed: int | None = None) -> Callable[[Any], int]:
        """Greedy on q(s); ``sample`` is epsilon-greedy with the final training epsilon."""
        if mode == "greedy":
            return lambda obs: int(self.q_values(obs).argmax()) + self.action_start
        rng = np.random.default_rng(seed)
        eps = self.cfg.eps_end

        def act(obs: Any) -> int:
            if rng.random() < eps:
                return int(rng.integers(self.n_actions)) + self.action_start
            return int(self.q_values(obs).argmax()) + self.action_start

        return act


__all__ = ["DQN"]
