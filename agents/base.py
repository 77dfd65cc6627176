"""What the training loop needs from an algorithm, for K seeds at once (K = 1 included).

:meth:`Agent.learn` is the whole update as a function of the parameters, the optimiser
state and the batch (:mod:`agents.descent`): eager, or one ``torch.compile`` graph.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch

from agents.config import REGISTRY, RMSPROP_ALPHA, RMSPROP_CENTERED, RMSPROP_EPS, CommonConfig
from agents.descent import LossFn, OptimizerStep, descend, optimizer_step, prepare_state
from agents.ensemble import seed_slice, stack_seeds, torch_generator

Device = torch.device | str


def td_loss(q: torch.Tensor, target: torch.Tensor, huber: bool) -> torch.Tensor:
    """Per-seed mean TD loss ``(K,)`` of predictions ``q`` and targets, both ``(K, B)``.

    Example:
        >>> td_loss(torch.zeros(2, 3), torch.tensor([[1.0, 1, 1], [2, 2, 2]]), huber=False).tolist()
        [1.0, 4.0]
    """
    if huber:
        return torch.nn.functional.smooth_l1_loss(q, target, reduction="none").mean(-1)
    return (q - target).pow(2).mean(-1)


class Agent:
    """Base class: seeds, devices, optimiser steps and per-seed state dicts.

    Subclasses set ``algo`` and fill ``modules`` / ``optimizers`` (checkpointed by name).

    Args:
        cfg: the algorithm's config (``cfg.seed`` is ignored: ``seeds`` rule).
        seeds: one seed per independent agent.
        obs_space: the single-env observation space.
        n_actions: number of task actions.
        action_start: the task space's ``start`` (task action = index + start).
        device: where the networks live.

    Example:
        >>> from agents.config import DQNConfig
        >>> from agents.dqn import DQN
        >>> agent = DQN(DQNConfig(), [3, 4], gym.spaces.Box(-1, 1, (4,)), 2)
        >>> sorted(agent.state_dict(1)), agent.state_dict(1)["modules"]["q"]["fc.weight"].shape
        (['modules', 'optimizers', 'rng'], torch.Size([1, 4, 64]))
    """

    algo: ClassVar[str] = ""
    #: Whether the agent acts through a saei surrogate env (its info holds the task action).
    surrogate: ClassVar[bool] = False
    #: Names of :meth:`act_stats`: their per-episode means are extra columns of metrics.csv.
    episode_stats: ClassVar[tuple[str, ...]] = ()

    def __init__(
        self,
        cfg: CommonConfig,
        seeds: Sequence[int],
        obs_space: gym.Space[Any],
        n_actions: int,
        action_start: int = 0,
        device: Device = "cpu",
    ) -> None:
        self.cfg = cfg
        self.seeds = [int(s) for s in seeds]
        self.k = len(self.seeds)
        self.obs_space = obs_space
        self.n_actions = int(n_actions)
        self.action_start = int(action_start)
        self.device = torch.device(device)
        self.modules: dict[str, torch.nn.Module] = {}
        self.optimizers: dict[str, torch.optim.Optimizer] = {}
        self.rngs = [np.random.default_rng([s, 1]) for s in self.seeds]
        #: How :meth:`descend` applies a step (``--compile optimizer`` compiles it).
        self.optimizer_step: OptimizerStep = optimizer_step
        self.build()
        for opt in self.optimizers.values():
            prepare_state(opt)

    def build(self) -> None:
        """Build the networks and optimisers (called once, at the end of ``__init__``)."""
        raise NotImplementedError

    def generators(self, stream: int) -> list[torch.Generator]:
        """One initialisation generator per seed for network ``stream``."""
        return [torch_generator(s, stream) for s in self.seeds]

    def make_optimizer(self, module: torch.nn.Module, lr: float = 0.0) -> torch.optim.Optimizer:
        """Fused Adam, or RMSProp with MinAtar's settings; ``lr`` 0 is the configured ``lr``."""
        params, rate = module.parameters(), lr or self.cfg.lr
        if self.cfg.optimizer == "rmsprop":
            return torch.optim.RMSprop(
                params, rate, RMSPROP_ALPHA, RMSPROP_EPS, centered=RMSPROP_CENTERED
            )
        return torch.optim.Adam(params, lr=rate, fused=True)

    def descend(
        self, optimizer: torch.optim.Optimizer, module: torch.nn.Module, loss_fn: LossFn
    ) -> Any:
        """:func:`agents.descent.descend`, clipped per seed at ``grad_clip``."""
        return descend(optimizer, module, loss_fn, self.cfg.grad_clip, self.optimizer_step)

    def obs_tensor(self, obs: np.ndarray) -> torch.Tensor:
        """``(K, *obs_shape)`` observations as a ``(K, 1, *obs_shape)`` tensor on the device."""
        return torch.from_numpy(np.ascontiguousarray(obs)).to(self.device).unsqueeze(1)

    def stored_action_shape(self) -> tuple[int, ...]:
        """Shape of one stored action (``()``: an index)."""
        return ()

    def act(self, obs: np.ndarray, eps: float) -> np.ndarray:
        """One action per seed for observations ``(K, ...)``, with exploration ``eps``."""
        raise NotImplementedError

    def act_stats(self) -> dict[str, np.ndarray]:
        """Diagnostics of the last :meth:`act`, one value per seed (:attr:`episode_stats`)."""
        return {}

    def stored_action(self, task_actions: np.ndarray, probs: np.ndarray | None) -> np.ndarray:
        """What the replay keeps, per seed, of the task actions and (surrogate envs) their probs."""
        raise NotImplementedError

    def update(self, batch: Any) -> dict[str, torch.Tensor]:
        """One gradient step per seed: :meth:`learn` on :meth:`learn_inputs`; losses ``(K,)``."""
        inputs = self.learn_inputs(batch)  # NumPy draws, outside any compiled graph
        with torch.no_grad():  # torch.func takes the gradients; nothing else needs a graph
            return self.learn(batch, *inputs)

    def learn_inputs(self, batch: Any) -> tuple[torch.Tensor, ...]:
        """The per-update random inputs of :meth:`learn` (none by default)."""
        return ()

    def learn(self, batch: Any, *inputs: torch.Tensor) -> dict[str, torch.Tensor]:
        """The update: forward, gradients, clipping, optimiser steps (one compiled graph)."""
        raise NotImplementedError

    def sync_target(self) -> None:
        """Update the target networks."""
        raise NotImplementedError

    def wrap_env(self, env: gym.Env[Any, Any], sampling: str = "sample") -> gym.Env[Any, Any]:
        """The env this agent acts on: the task env itself (DQN) or its surrogate (PSADPG)."""
        return env

    def eval_policy(self, mode: str = "greedy", seed: int | None = None) -> Callable[[Any], Any]:
        """Seed 0's obs -> action for :meth:`wrap_env`'s env, without exploration noise."""
        raise NotImplementedError

    def state_dict(self, k: int) -> dict[str, Any]:
        """Seed ``k``'s networks, optimiser state and exploration generator."""
        return {
            "modules": {name: seed_slice(m.state_dict(), k) for name, m in self.modules.items()},
            "optimizers": {
                name: seed_slice(o.state_dict(), k) for name, o in self.optimizers.items()
            },
            "rng": self.rngs[k].bit_generator.state,
        }

    def load_state_dicts(self, states: Sequence[dict[str, Any]], optimizers: bool = True) -> None:
        """Restore one :meth:`state_dict` per seed in place; ``optimizers=False``: networks only."""
        if len(states) != self.k:
            raise ValueError(f"expected {self.k} seed states, got {len(states)}")
        for name, m in self.modules.items():
            stacked = stack_seeds([s["modules"][name] for s in states])
            m.load_state_dict(stacked)  # copied into the parameters, on their device
        if optimizers:
            for name, o in self.optimizers.items():
                o.load_state_dict(stack_seeds([s["optimizers"][name] for s in states]))
                prepare_state(o)  # a checkpoint from before the first update has none
            for rng, s in zip(self.rngs, states, strict=True):
                rng.bit_generator.state = s["rng"]


def make_agent(
    algo: str,
    cfg: CommonConfig,
    seeds: Sequence[int],
    env: gym.Env[Any, Any],
    device: Device = "cpu",
) -> Agent:
    """The agents of ``algo`` (:data:`agents.config.REGISTRY`) for ``seeds`` on ``env``'s spaces.

    Example:
        >>> from agents.config import make_config
        >>> make_agent("dqn", make_config("dqn"), [0, 1], gym.make("Acrobot-v1")).k
        2
    """
    space: Any = env.action_space  # Discrete: agents.envs.make_task_env refuses others
    cls = REGISTRY[algo].agent_class()
    agent: Agent = cls(cfg, seeds, env.observation_space, int(space.n), int(space.start), device)
    return agent
