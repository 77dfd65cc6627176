"""What the training loop needs from an algorithm.

PSADPG and DQN share the loop, replay, networks and logging; they differ only
in :meth:`Agent.act` (action selection and the env they act on),
:meth:`Agent.stored_action` (what goes into the replay) and
:meth:`Agent.update`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch

from agents.config import CommonConfig
from agents.networks import is_image_space


class Agent:
    """Base class: seeding, optimiser construction, the state-dict plumbing.

    Subclasses set ``algo``, ``action_shape`` and ``action_dtype`` (what the
    replay stores) and fill ``self.modules`` / ``self.optimizers`` (saved in
    checkpoints by name).
    """

    algo: ClassVar[str] = ""
    action_shape: tuple[int, ...] = ()
    action_dtype: Any = np.int64

    def __init__(
        self, cfg: CommonConfig, obs_space: gym.Space[Any], n_actions: int, action_start: int = 0
    ) -> None:
        self.cfg = cfg
        self.obs_space = obs_space
        self.n_actions = int(n_actions)
        self.action_start = int(action_start)
        self.image = is_image_space(obs_space)
        self.modules: dict[str, torch.nn.Module] = {}
        self.optimizers: dict[str, torch.optim.Optimizer] = {}
        self.rng = np.random.default_rng([cfg.seed, 1])

    @staticmethod
    def seeded_init(seed: int, build: Callable[[], Any]) -> Any:
        """Run ``build`` with torch's RNG seeded by ``seed``, leaving the global RNG as it was."""
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            return build()

    def make_optimizer(self, module: torch.nn.Module, lr: float = 0.0) -> torch.optim.Optimizer:
        """Adam with learning rate ``lr`` (0: the configured ``lr``), fused kernel."""
        return torch.optim.Adam(module.parameters(), lr=lr or self.cfg.lr, fused=True)

    def clip(self, module: torch.nn.Module) -> None:
        """Clip the gradient norm of ``module`` if ``grad_clip`` is set."""
        if self.cfg.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(module.parameters(), self.cfg.grad_clip, foreach=True)

    def obs_tensor(self, obs: np.ndarray) -> torch.Tensor:
        """A batch-of-one tensor sharing memory with ``obs`` where possible."""
        return torch.from_numpy(np.ascontiguousarray(obs)).unsqueeze(0)

    # --- algorithm interface -------------------------------------------------
    def wrap_env(self, task_env: gym.Env[Any, Any]) -> gym.Env[Any, Any]:
        """The env this agent acts on (the task env for DQN, the SAEI for PSADPG)."""
        return task_env

    def act(self, obs: np.ndarray, eps: float) -> Any:
        """The action to send to :meth:`wrap_env`'s env, with exploration ``eps``."""
        raise NotImplementedError

    def stored_action(self, action: Any, info: dict[str, Any]) -> Any:
        """What the replay stores for ``action`` (given the step's ``info``)."""
        raise NotImplementedError

    def update(self, batch: Any) -> tuple[float, float | None]:
        """One gradient step on a minibatch; returns (critic/Q loss, actor loss or None)."""
        raise NotImplementedError

    def sync_target(self) -> None:
        """Update the target networks."""
        raise NotImplementedError

    def task_policy(self, mode: str = "greedy", seed: int | None = None) -> Callable[[Any], int]:
        """A callable obs -> task action for evaluation on the task env."""
        raise NotImplementedError

    # --- checkpoints ---------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Networks, optimisers and the agent's own RNG."""
        return {
            "modules": {k: m.state_dict() for k, m in self.modules.items()},
            "optimizers": {k: o.state_dict() for k, o in self.optimizers.items()},
            "rng": self.rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any], optimizers: bool = True) -> None:
        """Restore what :meth:`state_dict` saved (parameters copied in place).

        ``optimizers=False`` loads the networks only (enough for evaluation).
        """
        for k, m in self.modules.items():
            m.load_state_dict(state["modules"][k])
        if optimizers:
            for k, o in self.optimizers.items():
                o.load_state_dict(state["optimizers"][k])
            self.rng.bit_generator.state = state["rng"]


__all__ = ["Agent"]
