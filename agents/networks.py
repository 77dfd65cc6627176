"""Networks for K seeds at once (:mod:`agents.ensemble` layers): encoders, actor, critics.

An encoder flattens vectors or runs a ReLU conv stack over ``(C, H, W)`` frames; the
paper's fully connected layers follow (tanh for vectors, ReLU for frames). The critic
(and DQN's q-network) owns the encoder; PSADPG's actor reads it with gradients stopped,
as DrQ and SAC-AE do. PSADPG's critics Q(s, p) (:func:`make_critic`):

- ``expected``: Q(s, p) = p . q(s), the surrogate Q of the theorem (dQ/dp = q(s));
- ``concat``: the paper's state embedding and p merged by a fully connected layer,
  *with a nonlinearity after the merge*;
- ``concat-linear``: the paper's words read literally ("linearly merged"), which collapse
  to Q(s, p) = f(s) + c . p, the same dQ/dp in every state; kept to show that defect.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from agents.config import CRITICS
from agents.ensemble import EnsembleConvStack, EnsembleLinear, Generators
from agents.envs import ObservationSpaceError

#: Conv layers ``(out_channels, kernel, stride)`` by frame size.
NATURE_CONV = ((32, 8, 4), (64, 4, 2), (64, 3, 1))
MINATAR_CONV = ((16, 3, 1),)
Space = gym.Space[Any]
Activation = Callable[[torch.Tensor], torch.Tensor]
ACTIVATIONS: dict[str | None, Activation] = {"tanh": torch.tanh, "relu": F.relu, None: lambda x: x}


def is_image_space(space: Space) -> bool:
    """Whether ``space`` holds channel-first frame stacks ``(C, H, W)``.

    Example:
        >>> is_image_space(gym.spaces.Box(0, 255, (4, 84, 84), np.uint8))
        True
    """
    return isinstance(space, gym.spaces.Box) and len(space.shape) == 3


def conv_layers(frame_shape: Sequence[int]) -> tuple[tuple[int, int, int], ...]:
    """The conv encoder for frames of ``frame_shape`` (H, W): Nature DQN or MinAtar's.

    Example:
        >>> conv_layers((84, 84))[0], conv_layers((10, 10))
        ((32, 8, 4), ((16, 3, 1),))
    """
    return NATURE_CONV if min(frame_shape) >= 36 else MINATAR_CONV


class Encoder(nn.Module):
    """Observation ``Box`` -> features: flatten (vectors) or a ReLU conv stack (frames).

    Raises:
        ObservationSpaceError: (a ``TypeError``) not a ``Box``, or frames smaller than a kernel.

    Example:
        >>> enc = Encoder([torch.Generator()], gym.spaces.Box(0, 255, (4, 84, 84), np.uint8))
        >>> enc.out_dim, enc.activation, enc(torch.zeros(1, 2, 4, 84, 84)).shape
        (3136, 'relu', torch.Size([1, 2, 3136]))
    """

    def __init__(self, gens: Generators, obs_space: Space) -> None:
        super().__init__()
        if not isinstance(obs_space, gym.spaces.Box):
            raise ObservationSpaceError(f"expected a Box observation space, got {obs_space}")
        image = is_image_space(obs_space)
        self.activation = "relu" if image else "tanh"  # of the layers that read the features
        self.scale = 1.0 / 255.0 if obs_space.dtype == np.uint8 else 1.0
        self.conv: EnsembleConvStack | None = None
        self.out_dim = int(np.prod(obs_space.shape))
        if image:
            channels, *frame = obs_space.shape
            layers = conv_layers(frame)
            for _, kernel, stride in layers:
                if min(frame) < kernel:
                    raise ObservationSpaceError(
                        f"observation space {obs_space}: its (C, H, W) frames are smaller than "
                        f"the {kernel}x{kernel} kernel of the conv encoder"
                    )
                frame = [(size - kernel) // stride + 1 for size in frame]
            self.conv = EnsembleConvStack(gens, channels, layers)
            self.out_dim = layers[-1][0] * int(np.prod(frame))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = obs.to(torch.float32)
        if self.conv is None:
            return x.reshape(*obs.shape[:2], -1)
        features: torch.Tensor = self.conv(x * self.scale if self.scale != 1.0 else x)
        return features


class Actor(nn.Module):
    """The deterministic surrogate policy mu(s): features, hidden layer, softmax.

    Example:
        >>> p = Actor([torch.Generator()], 6, 64, 3, "tanh")(torch.zeros(1, 2, 6))
        >>> p.shape, bool(torch.allclose(p.sum(-1), torch.ones(1, 2)))
        (torch.Size([1, 2, 3]), True)
    """

    def __init__(self, gens: Generators, in_dim: int, hidden: int, n_actions: int, activation: str):
        super().__init__()
        self.fc = EnsembleLinear(gens, in_dim, hidden)
        self.head = EnsembleLinear(gens, hidden, n_actions)
        self.activation = activation

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        logits = self.head(ACTIVATIONS[self.activation](self.fc(features)))
        return torch.softmax(logits, dim=-1)


class _Torso(nn.Module):
    """An encoder and the fully connected layer after it."""

    def __init__(self, gens: Generators, obs_space: Space, hidden: int) -> None:
        super().__init__()
        self.encoder = Encoder(gens, obs_space)
        self.fc = EnsembleLinear(gens, self.encoder.out_dim, hidden)

    def embed(self, features: torch.Tensor) -> torch.Tensor:
        return ACTIVATIONS[self.encoder.activation](self.fc(features))


class QNetwork(_Torso):
    """DQN's q(s): encoder, hidden layer, one output per action, optionally dueling.

    Example:
        >>> net = QNetwork([torch.Generator()], gym.spaces.Box(-1, 1, (6,)), 64, 3, dueling=True)
        >>> net(torch.zeros(1, 5, 6)).shape
        torch.Size([1, 5, 3])
    """

    def __init__(
        self, gens: Generators, obs_space: Space, hidden: int, n_actions: int, dueling: bool = False
    ) -> None:
        super().__init__(gens, obs_space, hidden)
        self.head = EnsembleLinear(gens, hidden, n_actions)
        self.value = EnsembleLinear(gens, hidden, 1) if dueling else None

    def from_features(self, features: torch.Tensor) -> torch.Tensor:
        h = self.embed(features)
        q: torch.Tensor = self.head(h)
        return q if self.value is None else self.value(h) + q - q.mean(dim=-1, keepdim=True)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.from_features(self.encoder(obs))


class ExpectedCritic(nn.Module):
    """Q(s, p) = p . q(s): the surrogate Q of the theorem.

    Example:
        >>> critic = ExpectedCritic([torch.Generator()], gym.spaces.Box(-1, 1, (6,)), 64, 3)
        >>> f, onehot = critic.encoder(torch.randn(1, 4, 6)), torch.eye(3)[[0, 1, 2, 0]][None]
        >>> q = critic.q.from_features(f)
        >>> bool(torch.allclose(critic(f, onehot), q[0, torch.arange(4), [0, 1, 2, 0]]))
        True
    """

    def __init__(self, gens: Generators, obs_space: Space, hidden: int, n_actions: int):
        super().__init__()
        self.q = QNetwork(gens, obs_space, hidden, n_actions)
        self.encoder = self.q.encoder

    def forward(self, features: torch.Tensor, probs: torch.Tensor) -> torch.Tensor:
        return (self.q.from_features(features) * probs).sum(dim=-1)


class ConcatCritic(_Torso):
    """The paper's critic: the state embedding and p merged, then ``merge_activation``.

    Example:
        >>> critic = ConcatCritic([torch.Generator()], gym.spaces.Box(-1, 1, (6,)), 64, 3, "tanh")
        >>> critic(critic.encoder(torch.zeros(1, 2, 6)), torch.full((1, 2, 3), 1 / 3)).shape
        torch.Size([1, 2])
    """

    def __init__(
        self, gens: Generators, obs_space: Space, hidden: int, n_actions: int, merge: str | None
    ):
        super().__init__(gens, obs_space, hidden)
        self.merge = EnsembleLinear(gens, hidden + n_actions, hidden)
        self.out = EnsembleLinear(gens, hidden, 1)
        self.merge_activation = merge

    def forward(self, features: torch.Tensor, probs: torch.Tensor) -> torch.Tensor:
        merged = self.merge(torch.cat((self.embed(features), probs), dim=-1))
        q: torch.Tensor = self.out(ACTIVATIONS[self.merge_activation](merged))
        return q.squeeze(-1)


class TwinCritic(nn.Module):
    """TD3's twin critics of one kind on one shared encoder, ``(2, K, B)``, initialised apart.

    Example:
        >>> twin = TwinCritic("expected", [torch.Generator()], gym.spaces.Box(-1, 1, (6,)), 64, 3)
        >>> twin(twin.encoder(torch.zeros(1, 2, 6)), torch.full((1, 2, 3), 1 / 3)).shape
        torch.Size([2, 1, 2])
    """

    def __init__(self, kind: str, gens: Generators, obs_space: Space, hidden: int, n_actions: int):
        super().__init__()
        first, second = (make_critic(kind, gens, obs_space, hidden, n_actions) for _ in range(2))
        self.heads = nn.ModuleList([first, second])
        self.encoder: Encoder = first.encoder
        second.encoder = self.encoder  # shared (the unused one's draws only offset the init)
        if isinstance(second, ExpectedCritic):
            second.q.encoder = self.encoder

    def forward(self, features: torch.Tensor, probs: torch.Tensor) -> torch.Tensor:
        return torch.stack([head(features, probs) for head in self.heads])


def make_critic(
    kind: str, gens: Generators, obs_space: Space, hidden: int, n_actions: int
) -> ExpectedCritic | ConcatCritic:
    """Build the critic named ``kind`` (:data:`agents.config.CRITICS`).

    Example:
        >>> space = gym.spaces.Box(-1, 1, (6,))
        >>> make_critic("concat-linear", [torch.Generator()], space, 8, 3).merge_activation is None
        True
    """
    if kind == "expected":
        return ExpectedCritic(gens, obs_space, hidden, n_actions)
    if kind not in CRITICS:
        raise ValueError(f"unknown critic {kind!r}; expected one of {CRITICS}")
    merge = None if kind == "concat-linear" else "relu" if is_image_space(obs_space) else "tanh"
    return ConcatCritic(gens, obs_space, hidden, n_actions, merge)


def update_target(target: nn.Module, source: nn.Module, tau: float = 1.0) -> None:
    """Copy (``tau`` = 1) or Polyak-average ``source``'s parameters into ``target``.

    Example:
        >>> a, b = (EnsembleLinear([torch.Generator().manual_seed(s)], 2, 2) for s in (0, 1))
        >>> update_target(a, b)
        >>> bool(torch.equal(a.weight, b.weight))
        True
    """
    with torch.no_grad():
        tp: list[torch.Tensor] = list(target.parameters())
        sp: list[torch.Tensor] = list(source.parameters())
        if tau >= 1.0:
            torch._foreach_copy_(tp, sp)
        else:
            torch._foreach_lerp_(tp, sp, tau)
