"""Hyperparameters: one dataclass per algorithm, with the paper's defaults.

Classic control follows the paper (Wang & Jing, "Experiment": Adam, lr 5e-4, gamma 1.0, a hard
target update every 1000 steps, epsilon 1.0 -> 0.02 over 100000 steps, 64-unit tanh layers) and,
where it is silent, the OpenAI-baselines DQN it follows (replay 50000, batch 32, learning starts
at 1000, one update per step). :func:`atari_overrides` holds what must differ on Atari (Nature
DQN torso, 512 units), :func:`minatar_overrides` MinAtar's own DQN settings.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import re
import typing
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Literal, get_args

CriticKind = Literal["expected", "concat", "concat-linear"]
Store = Literal["onehot", "probs", "interpolated"]
Loss = Literal["mse", "huber"]
Optimizer = Literal["adam", "rmsprop"]
#: The critic kinds of PSADPG (:func:`agents.networks.make_critic` builds each).
CRITICS: tuple[str, ...] = get_args(CriticKind)

#: MinAtar's RMSProp (examples/dqn.py): SQUARED_GRAD_MOMENTUM, MIN_SQUARED_GRAD, centered.
RMSPROP_ALPHA = 0.95
RMSPROP_EPS = 0.01
RMSPROP_CENTERED = True

#: Seeds are NumPy's: integers in ``[0, SEED_BOUND)``.
SEED_BOUND = 2**32
#: The most ``torch_threads``: fixed (not this machine's cores), so a config resumes anywhere.
MAX_TORCH_THREADS = 256
Range = tuple[float, float | None, bool]  # low, high (None: unbounded; included), low included


class ConfigError(ValueError):
    """A setting is unknown or out of range (one line naming it)."""


def check_seeds(seeds: Sequence[int]) -> None:
    """Raise ``ConfigError`` unless every seed is in ``[0, 2**32)`` and none repeats.

    Example:
        >>> check_seeds([0, 1, 2**32 - 1])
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


def literal_choices(cls: type[CommonConfig]) -> dict[str, tuple[str, ...]]:
    """The allowed values of each ``Literal`` setting of the config class ``cls``.

    Example:
        >>> literal_choices(DQNConfig)["loss"]
        ('mse', 'huber')
    """
    hints = typing.get_type_hints(cls)
    return {k: get_args(t) for k, t in hints.items() if typing.get_origin(t) is Literal}


@dataclass
class CommonConfig:
    """Settings shared by every algorithm: environment, loop, replay, schedule.

    Args:
        env_id: Gymnasium id of the task env (discrete actions), e.g. ``ALE/Amidar-v5``.
        seed: seeds the networks, the replay, the env and its sampling (one config per seed).
        optimizer: ``adam`` (the paper's) or ``rmsprop``, MinAtar's (:data:`RMSPROP_ALPHA`, ...).
        learning_starts: environment steps before the first update.
        train_freq: one update every ``train_freq`` environment steps.
        target_update: steps between target-network updates (``tau`` 1.0: a hard copy).
        eps_steps: steps over which epsilon is annealed linearly from ``eps_start``.
        n_step: length of the bootstrapped return (1 is the paper's TD(0)).
        hidden: width of the fully connected layers (64 classic, 512 Atari).
        loss: critic / Q loss, ``mse`` (Algorithm 1) or ``huber`` (baselines DQN).
        grad_clip: max gradient norm, 0 for none.
        clip_rewards: clip rewards to their sign for learning (logged returns are the true ones).
        checkpoint_every: steps between checkpoints (0: only at the end / on a signal).
        torch_threads: ``torch.set_num_threads``; 1 is fastest for these small nets.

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

    #: Each number's range (one table, so that every message is written once).
    RANGES: ClassVar[dict[str, Range]] = {
        **dict.fromkeys(("total_steps", "buffer_size", "batch_size", "n_step"), (1, None, True)),
        **dict.fromkeys(("target_update", "train_freq", "hidden"), (1, None, True)),
        "torch_threads": (1, None, True),
        **dict.fromkeys(("learning_starts", "eps_steps", "checkpoint_every"), (0, None, True)),
        **dict.fromkeys(("gamma", "eps_start", "eps_end"), (0, 1, True)),
        "tau": (0, 1, False),
        "lr": (0, None, False),
        "grad_clip": (0, None, True),
    }

    def validate(self) -> None:
        """Raise ``ConfigError`` naming the first setting that is not finite or out of range.

        Example:
            >>> PSADPGConfig(critic="linear").validate()
            Traceback (most recent call last):
            ...
            agents.config.ConfigError: critic must be one of (...), got 'linear'
            >>> CommonConfig(batch_size=0).validate()
            Traceback (most recent call last):
            ...
            agents.config.ConfigError: batch_size must be >= 1, got 0
        """
        for f in dataclasses.fields(self):  # first: NaN fails every comparison below
            value = getattr(self, f.name)
            if isinstance(value, float) and not math.isfinite(value):
                raise ConfigError(f"{f.name} must be a finite number, got {value}")
        for name, (low, high, closed) in self.RANGES.items():
            value = getattr(self, name)
            above = low <= value if closed else low < value
            if high is None and not above:
                raise ConfigError(f"{name} must be {'>=' if closed else '>'} {low}, got {value}")
            if high is not None and not (above and value <= high):
                bracket = "[" if closed else "("
                raise ConfigError(f"{name} must be in {bracket}{low}, {high}], got {value}")
        for name, allowed in literal_choices(type(self)).items():
            if getattr(self, name) not in allowed:
                raise ConfigError(f"{name} must be one of {allowed}, got {getattr(self, name)!r}")
        check_seeds([self.seed])
        if self.torch_threads > MAX_TORCH_THREADS:
            raise ConfigError(
                f"torch_threads must be <= {MAX_TORCH_THREADS}, got {self.torch_threads}"
            )
        if self.buffer_size < self.batch_size:
            raise ConfigError(
                f"buffer_size ({self.buffer_size}) must be >= batch_size ({self.batch_size})"
            )


@dataclass
class PSADPGConfig(CommonConfig):
    """PSADPG: DDPG on the surrogate interface with a softmax actor.

    Args:
        critic: one of :data:`CRITICS`; ``concat``, the paper's, was the best on Acrobot-v1.
        store: the critic input of stored transitions: ``onehot`` (the sampled action, the
            paper's), ``probs`` (the vector it was sampled from) or ``interpolated`` (DA-AC's
            interpolated critic learning, arXiv 2506.16608: ``w * p + (1 - w) * onehot(a)``,
            ``w ~ U[0, 1]`` per sampled transition).
        actor_lr: the actor's learning rate; 0 means ``lr``.
        twin_critics: two critic heads on one encoder, the target their minimum (TD3's).
        ent_coef: alpha in the actor's ``Q(s, mu(s)) + alpha * H(mu(s))``: ``"0"`` (the paper),
            a number >= 0, or ``"auto"`` (learned per seed, SAC's rule). The target gets the
            soft value ``mu'(s') . q'(s') + alpha * H(mu'(s'))`` too, as SAC's: the critic then
            estimates the entropy-regularised return that the actor ascends, so the actor values
            the entropy of later steps as well as this one's (with a hard target the bonus would
            count at this step only).
        target_entropy_ratio: ``ent_coef="auto"``'s target entropy over ``log(n)``, in (0, 1].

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

    RANGES: ClassVar[dict[str, Range]] = {
        **CommonConfig.RANGES,
        "actor_lr": (0, None, True),
        "target_entropy_ratio": (0, 1, False),
    }

    def alpha(self) -> float | None:
        """The fixed entropy coefficient, or ``None`` for ``ent_coef="auto"``.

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
        """Check the common settings and ``ent_coef`` (see :meth:`CommonConfig.validate`)."""
        super().validate()
        self.alpha()


@dataclass
class DQNConfig(CommonConfig):
    """DQN baseline with the same torso and defaults as PSADPG (``double``: Double-DQN targets).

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

    The constants of kenjyoung/MinAtar ``examples/dqn.py``, its ``optim.RMSprop`` and
    ``smooth_l1_loss`` (its 3x3x16 conv: :func:`agents.networks.conv_layers`). One difference:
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
    """Build and validate the config of ``algo`` (a name of :data:`REGISTRY`) with ``overrides``.

    Example:
        >>> make_config("dqn", double=True).double
        True
    """
    if algo not in REGISTRY:
        raise ConfigError(f"unknown algorithm {algo!r}; expected one of {tuple(REGISTRY)}")
    cls = REGISTRY[algo].config
    unknown = sorted(set(overrides) - {f.name for f in dataclasses.fields(cls)})
    if unknown:
        raise ConfigError(f"unknown {algo} settings: {', '.join(unknown)}")
    cfg = cls(**overrides)
    cfg.validate()
    return cfg


__all__ = ["CRITICS", "MAX_TORCH_THREADS", "REGISTRY", "RUN_NAME", "SEED_BOUND", "AlgorithmSpec"]
__all__ += ["CommonConfig", "ConfigError", "DQNConfig", "PSADPGConfig", "atari_overrides"]
__all__ += ["check_seeds", "literal_choices", "make_config", "minatar_overrides", "run_name"]
