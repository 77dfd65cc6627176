"""Hyperparameters: one dataclass per algorithm, with the paper's defaults.

The classic-control defaults are the paper's (Wang & Jing, "Experiment"):
Adam, learning rate 5e-4, gamma 1.0, a hard target update every 1000 steps,
epsilon annealed linearly from 1.0 to 0.02 over the first 100000 steps, 64-unit
tanh layers. What the paper leaves to the OpenAI-baselines DQN it follows is
taken from there: replay 50000, batch 32, learning starts at 1000, one update
per environment step.

For Atari the paper says only "the setup is almost the same" (Nature DQN
torso, 512-unit ReLU layers); :func:`atari_overrides` holds the values that
must differ there. On MinAtar, :func:`minatar_overrides` holds the settings of
MinAtar's own DQN, for DQN and PSADPG alike.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal, get_args


class ConfigError(ValueError):
    """A setting is unknown or out of range (one line naming it)."""


CriticKind = Literal["expected", "concat", "concat-linear"]
Store = Literal["onehot", "probs", "interpolated"]
Loss = Literal["mse", "huber"]
Optimizer = Literal["adam", "rmsprop"]
#: The critic kinds of PSADPG (:func:`agents.networks.make_critic` builds each).
CRITICS: tuple[str, ...] = get_args(CriticKind)
STORES: tuple[str, ...] = get_args(Store)
LOSSES: tuple[str, ...] = get_args(Loss)
OPTIMIZERS: tuple[str, ...] = get_args(Optimizer)

#: MinAtar's RMSProp (examples/dqn.py): SQUARED_GRAD_MOMENTUM, MIN_SQUARED_GRAD, centered.
RMSPROP_ALPHA = 0.95
RMSPROP_EPS = 0.01
RMSPROP_CENTERED = True

#: Seeds are NumPy's: integers in ``[0, SEED_BOUND)``.
SEED_BOUND = 2**32
#: The most ``torch_threads`` a config may ask for (see :class:`CommonConfig`).
MAX_TORCH_THREADS = 256


def check_seeds(seeds: Sequence[int]) -> None:
    """Raise ``ConfigError`` unless every seed is in ``[0, 2**32)`` and none repeats.

    Example:
        >>> check_seeds([0, 1, 2**32 - 1])
        >>> check_seeds([0, -1])
        Traceback (most recent call last):
        ...
        agents.config.ConfigError: seed must be in [0, 2**32), got -1
        >>> check_seeds([3, 3])
        Traceback (most recent call last):
        ...
        agents.config.ConfigError: seeds must be distinct, got [3, 3]
    """
    for seed in seeds:
        if not 0 <= seed < SEED_BOUND:
            raise ConfigError(f"seed must be in [0, 2**32), got {seed}")
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"seeds must be distinct, got {list(seeds)}")


@dataclass
class CommonConfig:
    """Settings shared by every algorithm: environment, loop, replay, schedule.

    Args:
        env_id: Gymnasium id of the task env (discrete actions), e.g. ``ALE/Amidar-v5``.
        seed: seeds the networks, the replay sampling, the env and its sampling
            (a run of several seeds has one config per seed).
        lr: learning rate (actor and critic alike).
        optimizer: ``adam`` (the paper's) or ``rmsprop``: centered RMSProp with
            MinAtar's ``alpha=0.95``, ``eps=0.01`` (:data:`RMSPROP_ALPHA`, ...).
        learning_starts: environment steps before the first update.
        train_freq: one update every ``train_freq`` environment steps.
        target_update: steps between target-network updates.
        tau: target update coefficient; 1.0 is the paper's hard copy.
        eps_steps: steps over which epsilon is annealed linearly from ``eps_start``.
        n_step: length of the bootstrapped return (1 is the paper's TD(0)).
        hidden: width of the fully connected layers (64 classic, 512 Atari).
        loss: critic / Q loss, ``mse`` (Algorithm 1) or ``huber`` (baselines DQN).
        grad_clip: max gradient norm, 0 for none.
        clip_rewards: clip rewards to their sign for learning (Atari); logged
            returns are always the true ones.
        checkpoint_every: steps between checkpoints (0: only at the end / on a signal).
        torch_threads: ``torch.set_num_threads``; 1 is fastest for these small nets.
            At most :data:`MAX_TORCH_THREADS`, a fixed bound (not this machine's
            cores) so a config stays valid wherever it is resumed.

    Example:
        >>> CommonConfig().lr, CommonConfig().gamma, CommonConfig().eps_steps
        (0.0005, 1.0, 100000)
    """

    env_id: str = "Acrobot-v1"
    total_steps: int = 200_000
    seed: int = 0
    lr: float = 5e-4
    optimizer: Optimizer = "adam"
    gamma: float = 1.0
    buffer_size: int = 50_000
    batch_size: int = 32
    learning_starts: int = 1_000
    train_freq: int = 1
    target_update: int = 1_000
    tau: float = 1.0
    eps_start: float = 1.0
    eps_end: float = 0.02
    eps_steps: int = 100_000
    n_step: int = 1
    hidden: int = 64
    loss: Loss = "mse"
    grad_clip: float = 0.0
    clip_rewards: bool = False
    checkpoint_every: int = 10_000
    torch_threads: int = 1

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first setting that is not finite or out of range.

        Example:
            >>> CommonConfig(batch_size=0).validate()
            Traceback (most recent call last):
            ...
            agents.config.ConfigError: batch_size must be >= 1, got 0
            >>> CommonConfig(lr=float("nan")).validate()
            Traceback (most recent call last):
            ...
            agents.config.ConfigError: lr must be a finite number, got nan
        """
        for f in dataclasses.fields(self):  # first: NaN fails every comparison below
            value = getattr(self, f.name)
            if isinstance(value, float) and not math.isfinite(value):
                raise ConfigError(f"{f.name} must be a finite number, got {value}")
        positive = ("total_steps", "buffer_size", "batch_size", "train_freq", "target_update")
        for name in (*positive, "n_step", "hidden", "torch_threads"):
            value = getattr(self, name)
            if value < 1:
                raise ConfigError(f"{name} must be >= 1, got {value}")
        check_seeds([self.seed])
        if self.torch_threads > MAX_TORCH_THREADS:
            raise ConfigError(
                f"torch_threads must be <= {MAX_TORCH_THREADS}, got {self.torch_threads}"
            )
        for name in ("learning_starts", "eps_steps", "checkpoint_every"):
            value = getattr(self, name)
            if value < 0:
                raise ConfigError(f"{name} must be >= 0, got {value}")
        if not 0.0 <= self.gamma <= 1.0:
            raise ConfigError(f"gamma must be in [0, 1], got {self.gamma}")
        if not 0.0 < self.tau <= 1.0:
            raise ConfigError(f"tau must be in (0, 1], got {self.tau}")
        for name in ("eps_start", "eps_end"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ConfigError(f"{name} must be in [0, 1], got {value}")
        if self.lr <= 0:
            raise ConfigError(f"lr must be > 0, got {self.lr}")
        if self.grad_clip < 0:
            raise ConfigError(f"grad_clip must be >= 0, got {self.grad_clip}")
        if self.optimizer not in OPTIMIZERS:
            raise ConfigError(f"optimizer must be one of {OPTIMIZERS}, got {self.optimizer!r}")
        if self.loss not in LOSSES:
            raise ConfigError(f"loss must be one of {LOSSES}, got {self.loss!r}")
        if self.buffer_size < self.batch_size:
            raise ConfigError(
                f"buffer_size ({self.buffer_size}) must be >= batch_size ({self.batch_size})"
            )


@dataclass
class PSADPGConfig(CommonConfig):
    """PSADPG: DDPG on the surrogate interface with a softmax actor.

    Args:
        critic: one of :data:`CRITICS` (see :mod:`agents.networks`); ``concat``,
            the paper's, was the best of the two on Acrobot-v1 (``docs/results.md``).
        store: the critic input of stored transitions: ``onehot``, the sampled
            task action (the paper's); ``probs``, the vector it was sampled from
            (ablation); ``interpolated``: DA-AC's interpolated critic learning (He,
            Mahmood & White, arXiv 2506.16608), ``w * p + (1 - w) * onehot(a)``
            with ``w ~ U[0, 1]`` drawn afresh per sampled transition.
        actor_lr: the actor's learning rate; 0 means ``lr``. Where the optimum is
            stochastic (the short corridor), a smaller one lets p settle instead of
            swinging between the vertices (Adam steps by about ``lr`` whatever dQ/dp).
        twin_critics: two critic heads on one encoder, trained on the same target,
            which takes their minimum (TD3's clipped double Q); the actor ascends head 1.
        ent_coef: alpha in the actor's ``Q(s, mu(s)) + alpha * H(mu(s))``: ``"0"``
            (the paper), a number >= 0, or ``"auto"`` (learned per seed in log space
            from 1, SAC's rule, so that H tracks ``target_entropy_ratio * log(n)``).
            With alpha > 0 the target gets the soft value too, as in SAC.
        target_entropy_ratio: the target entropy of ``ent_coef="auto"`` as a
            fraction of the uniform policy's, in (0, 1] (CleanRL's discrete SAC: 0.89).

    Example:
        >>> PSADPGConfig().critic, PSADPGConfig().store, PSADPGConfig().ent_coef
        ('concat', 'onehot', '0')
    """

    critic: CriticKind = "concat"
    store: Store = "onehot"
    actor_lr: float = 0.0
    twin_critics: bool = False
    ent_coef: str = "0"
    target_entropy_ratio: float = 0.89

    def alpha(self) -> float | None:
        """The fixed entropy coefficient, or ``None`` for ``ent_coef="auto"``.

        Raises:
            ConfigError: ``ent_coef`` is neither ``"auto"`` nor a number >= 0.

        Example:
            >>> PSADPGConfig(ent_coef="0.05").alpha(), PSADPGConfig(ent_coef="auto").alpha()
            (0.05, None)
            >>> PSADPGConfig(ent_coef="-1").alpha()
            Traceback (most recent call last):
            ...
            agents.config.ConfigError: ent_coef must be 0, 'auto' or a finite number >= 0, got '-1'
        """
        if self.ent_coef == "auto":
            return None
        try:
            alpha = float(self.ent_coef)
        except ValueError:
            alpha = math.nan
        if not (math.isfinite(alpha) and alpha >= 0):
            raise ConfigError(
                f"ent_coef must be 0, 'auto' or a finite number >= 0, got {self.ent_coef!r}"
            )
        return alpha

    def validate(self) -> None:
        """Check the common settings and the PSADPG ones.

        Example:
            >>> PSADPGConfig(critic="linear").validate()
            Traceback (most recent call last):
            ...
            agents.config.ConfigError: critic must be one of (...), got 'linear'
        """
        super().validate()
        if self.critic not in CRITICS:
            raise ConfigError(f"critic must be one of {CRITICS}, got {self.critic!r}")
        if self.store not in STORES:
            raise ConfigError(f"store must be one of {STORES}, got {self.store!r}")
        if self.actor_lr < 0:
            raise ConfigError(f"actor_lr must be >= 0 (0: same as lr), got {self.actor_lr}")
        self.alpha()
        if not 0.0 < self.target_entropy_ratio <= 1.0:
            raise ConfigError(
                f"target_entropy_ratio must be in (0, 1], got {self.target_entropy_ratio}"
            )


@dataclass
class DQNConfig(CommonConfig):
    """DQN baseline with the same torso and defaults as PSADPG.

    Args:
        double: Double-DQN targets.
        dueling: dueling head.

    Example:
        >>> DQNConfig().loss, DQNConfig(double=True).double
        ('huber', True)
    """

    loss: Loss = "huber"
    double: bool = False
    dueling: bool = False


@dataclass(frozen=True)
class AlgorithmSpec:
    """One registered algorithm: its config class and its agent class (``"module:Class"``).

    The agent is imported on first use, so code that only reads configs stays free of torch.

    Example:
        >>> REGISTRY["dqn"].agent_class().__name__
        'DQN'
    """

    config: type[CommonConfig]
    agent: str

    def agent_class(self) -> type[Any]:
        """The agent class, imported now."""
        module, name = self.agent.split(":")
        return getattr(importlib.import_module(module), name)  # type: ignore[no-any-return]


#: The one registry of algorithms: the CLI, the loop, the plots and the benchmarks read it.
REGISTRY: dict[str, AlgorithmSpec] = {
    "psadpg": AlgorithmSpec(PSADPGConfig, "agents.psadpg:PSADPG"),
    "dqn": AlgorithmSpec(DQNConfig, "agents.dqn:DQN"),
}
#: A run directory's name, ``ALGO-ENV-seedS`` (``/`` in env ids becomes ``-``).
RUN_NAME = re.compile(rf"^(?P<algo>{'|'.join(REGISTRY)})-(?P<env>.+)-seed(?P<seed>\d+)$")


def run_name(algo: str, env_id: str, seed: int) -> str:
    """The name of ``algo``'s run directory for ``env_id`` and ``seed`` (see :data:`RUN_NAME`).

    Example:
        >>> run_name("psadpg", "ALE/Amidar-v5", 0)
        'psadpg-ALE-Amidar-v5-seed0'
        >>> RUN_NAME.match(run_name("dqn", "MinAtar/Breakout-v1", 3))["env"]
        'MinAtar-Breakout-v1'
    """
    return f"{algo}-{env_id.replace('/', '-')}-seed{seed}"


def atari_overrides() -> dict[str, Any]:
    """Defaults that replace the classic-control ones on Atari envs.

    Example:
        >>> atari_overrides()["hidden"]
        512
    """
    return {
        "hidden": 512,
        "lr": 1e-4,
        "gamma": 0.99,
        "buffer_size": 100_000,
        "learning_starts": 10_000,
        "train_freq": 4,
        "eps_end": 0.01,
        "clip_rewards": True,
        "checkpoint_every": 50_000,
    }


def minatar_overrides() -> dict[str, Any]:
    """Defaults that replace the classic-control ones on MinAtar envs (both algorithms).

    The constants at the top of kenjyoung/MinAtar ``examples/dqn.py``, its
    ``optim.RMSprop`` call and ``smooth_l1_loss``; its one 3x3x16 conv is picked
    by :func:`agents.networks.conv_layers` for 10x10 frames. One difference:
    MinAtar anneals epsilon over the 100000 frames *after* the 5000 random ones.

    Example:
        >>> o = minatar_overrides()
        >>> o["hidden"], o["optimizer"], o["lr"], o["eps_end"]
        (128, 'rmsprop', 0.00025, 0.1)
    """
    return {
        "hidden": 128,
        "optimizer": "rmsprop",
        "lr": 2.5e-4,
        "gamma": 0.99,
        "buffer_size": 100_000,
        "batch_size": 32,
        "learning_starts": 5_000,
        "train_freq": 1,
        "target_update": 1_000,
        "eps_start": 1.0,
        "eps_end": 0.1,
        "eps_steps": 100_000,
        "loss": "huber",
        "clip_rewards": False,
        "checkpoint_every": 50_000,
    }


def make_config(algo: str, **overrides: Any) -> CommonConfig:
    """Build and validate the config of ``algo`` with ``overrides`` applied.

    Args:
        algo: a name of :data:`REGISTRY` (``psadpg``, ``dqn``).
        **overrides: field values; unknown names raise ``ConfigError``.

    Example:
        >>> make_config("dqn", double=True).double
        True
    """
    if algo not in REGISTRY:
        raise ConfigError(f"unknown algorithm {algo!r}; expected one of {tuple(REGISTRY)}")
    cls = REGISTRY[algo].config
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise ConfigError(f"unknown {algo} settings: {', '.join(unknown)}")
    cfg = cls(**overrides)
    cfg.validate()
    return cfg


def config_fields(algo: str) -> list[dataclasses.Field[Any]]:
    """The dataclass fields of ``algo``'s config (used to build CLI flags).

    Example:
        >>> "critic" in [f.name for f in config_fields("psadpg")]
        True
    """
    return list(dataclasses.fields(REGISTRY[algo].config))


__all__ = [
    "CRITICS",
    "MAX_TORCH_THREADS",
    "SEED_BOUND",
    "REGISTRY",
    "RUN_NAME",
    "AlgorithmSpec",
    "run_name",
    "OPTIMIZERS",
    "CommonConfig",
    "ConfigError",
    "DQNConfig",
    "PSADPGConfig",
    "atari_overrides",
    "minatar_overrides",
    "config_fields",
    "check_seeds",
    "make_config",
]
