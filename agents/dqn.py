"""DQN baseline (optionally Double-DQN and dueling) with PSADPG's torso and defaults."""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from torch.func import functional_call

from agents.base import Agent, td_loss
from agents.config import DQNConfig
from agents.networks import QNetwork, update_target
from agents.replay import Batch


class DQN(Agent):
    """DQN agents, one per seed: epsilon-greedy on q(s), Huber loss, hard target copies.

    Args: as :class:`agents.base.Agent`, with a :class:`~agents.config.DQNConfig`.

    Example:
        >>> import gymnasium as gym
        >>> from agents.config import DQNConfig
        >>> agent = DQN(DQNConfig(), [0, 1, 2], gym.spaces.Box(-1, 1, (6,)), 3)
        >>> agent.act(np.zeros((3, 6), np.float32), eps=0.0).shape
        (3,)
    """

    algo = "dqn"

    cfg: DQNConfig

    def build(self) -> None:
        cfg, n = self.cfg, self.n_actions
        self.q = QNetwork(self.generators(0), self.obs_space, cfg.hidden, n, cfg.dueling)
        self.q.to(self.device)
        self.q_target = copy.deepcopy(self.q).requires_grad_(False)
        self.opt = self.make_optimizer(self.q)
        self.modules = {"q": self.q, "q_target": self.q_target}
        self.optimizers = {"q": self.opt}

    def greedy(self, obs: torch.Tensor) -> np.ndarray:
        """argmax_a q(s, a) for observations ``(K, B, ...)``, shape ``(K, B)``."""
        with torch.no_grad():
            out: np.ndarray = self.q(obs).argmax(-1).cpu().numpy()
        return out

    def act(self, obs: np.ndarray, eps: float) -> np.ndarray:
        """Epsilon-greedy task actions ``(K,)``; each seed draws from its own generator."""
        explore = np.array([eps > 0.0 and rng.random() < eps for rng in self.rngs])
        actions = np.zeros(self.k, np.int64)
        if not explore.all():  # no forward pass while every seed explores
            actions = self.greedy(self.obs_tensor(obs))[:, 0]
        for k in np.flatnonzero(explore):
            actions[k] = self.rngs[k].integers(self.n_actions)
        return actions + self.action_start

    def stored_action(self, task_actions: np.ndarray, probs: np.ndarray | None) -> np.ndarray:
        """The action indices."""
        return np.asarray(task_actions - self.action_start)

    def learn(self, batch: Batch, *inputs: torch.Tensor) -> dict[str, torch.Tensor]:
        """One TD step: y = r + gamma**k (1 - terminated) max_a q'(s', a) (or Double-DQN)."""
        q_next_all = self.q_target(batch.next_obs)
        if self.cfg.double:
            best = self.q(batch.next_obs).argmax(-1, keepdim=True)
            q_next = q_next_all.gather(-1, best).squeeze(-1)
        else:
            q_next = q_next_all.max(-1).values
        target = batch.reward + batch.discount * (1.0 - batch.terminated) * q_next
        huber = self.cfg.loss == "huber"

        def td(params: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
            q_all = functional_call(self.q, params, (batch.obs,))
            loss = td_loss(q_all.gather(-1, batch.action.unsqueeze(-1)).squeeze(-1), target, huber)
            return loss.sum(), loss

        return {"loss": self.descend(self.opt, self.q, td)}

    def sync_target(self) -> None:
        """Hard (tau = 1) or soft target update."""
        update_target(self.q_target, self.q, self.cfg.tau)

    def eval_policy(self, mode: str = "greedy", seed: int | None = None) -> Callable[[Any], Any]:
        """Seed 0 greedy on q(s); ``sample`` is epsilon-greedy with the final training epsilon."""
        rng = np.random.default_rng(seed)
        eps = 0.0 if mode == "greedy" else self.cfg.eps_end

        def act(obs: Any) -> int:
            if eps > 0.0 and rng.random() < eps:
                return int(rng.integers(self.n_actions)) + self.action_start
            greedy = self.greedy(self.obs_tensor(np.asarray(obs)[None]))
            return int(greedy[0, 0]) + self.action_start

        return act
