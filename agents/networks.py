"""Networks: torsos, the softmax actor, the critics Q(s, p) and the DQN head.

Two torsos: a one-layer tanh MLP for vector observations (the paper's 64
units) and the Nature-DQN convolutional torso for stacked 84x84 uint8 frames
(scaled to [0, 1] inside the network, so observations stay uint8 until here).

Critics Q(s, p) for PSADPG, selected by name in :func:`make_critic`:

- ``expected``: Q(s, p) = p . q(s) with a DQN-style head q(s) (one output per
  action). This is the surrogate Q-function of the theorem: linear in p, state
  dependent, Q(s, one_hot(a)) is the task Q-value and dQ/dp = q(s).
- ``concat``: the paper's architecture, the state embedding concatenated with p
  and merged by a fully connected layer, *with a nonlinearity after the merge*.
- ``concat-linear``: the paper's words read literally ("linearly merged", then
  "another linear layer"). Without a nonlinearity the critic collapses to
  Q(s, p) = f(s) + c . p with the same c in every state, so dQ/dp cannot depend
  on the state and the actor gets the same gradient everywhere. It is kept only
  so the tests can show that defect.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F


def is_image_space(space: gym.Space[object]) -> bool:
    """Whether ``space`` is a stack of uint8 frames (channels, height, width).

    Example:
        >>> is_image_space(gym.spaces.Box(0, 255, (4, 84, 84), np.uint8))
        True
        >>> is_image_space(gym.spaces.Box(-1, 1, (6,), np.float32))
        False
    """
    return (
        isinstance(space, gym.spaces.Box)
        and space.dtype == np.uint8
        and len(space.shape) == 3
        and space.shape[1:] == (84, 84)
    )


class MLPTorso(nn.Module):
    """One fully connected layer with tanh: obs -> ``hidden`` features.

    Example:
        >>> MLPTorso(6, 64)(torch.zeros(2, 6)).shape
        torch.Size([2, 64])
    """

    def __init__(self, obs_dim: int, hidden: int = 64) -> None:
        super().__init__()
        self.fc = nn.Linear(obs_dim, hidden)
        self.out_dim = hidden

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.fc(obs))


class NatureTorso(nn.Module):
    """The Nature-DQN convolutional torso with a ``hidden``-unit ReLU layer.

    Takes uint8 frames (batch, 4, 84, 84) and scales them by 1/255 itself.

    Example:
        >>> NatureTorso(4, 512)(torch.zeros(1, 4, 84, 84, dtype=torch.uint8)).shape
        torch.Size([1, 512])
    """

    def __init__(self, in_channels: int = 4, hidden: int = 512) -> None:
        super().__init__()
        self.conv = nn.Sequential(
            nn.Conv2d(in_channels, 32, 8, stride=4),
            nn.ReLU(),
            nn.Conv2d(32, 64, 4, stride=2),
            nn.ReLU(),
            nn.Conv2d(64, 64, 3, stride=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        self.fc = nn.Linear(64 * 7 * 7, hidden)
        self.out_dim = hidden

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = obs.to(torch.float32) * (1.0 / 255.0)
        return F.relu(self.fc(self.conv(x)))


def make_torso(obs_space: gym.Space[object], hidden: int) -> MLPTorso | NatureTorso:
    """The torso that fits ``obs_space``: conv for frame stacks, MLP otherwise.

    Args:
        obs_space: a ``Box``; frame stacks are uint8 (k, 84, 84).
        hidden: width of the torso's output.

    Example:
        >>> make_torso(gym.spaces.Box(-1, 1, (4,), np.float32), 64).out_dim
        64
    """
    if not isinstance(obs_space, gym.spaces.Box):
        raise TypeError(f"expected a Box observation space, got {obs_space}")
    if is_image_space(obs_space):
        return NatureTorso(int(obs_space.shape[0]), hidden)
    return MLPTorso(int(np.prod(obs_space.shape)), hidden)


class Actor(nn.Module):
    """Deterministic surrogate policy mu(s): torso -> n logits -> softmax.

    Example:
        >>> actor = Actor(MLPTorso(6, 64), 3)
        >>> p = actor(torch.zeros(2, 6))
        >>> p.shape, bool(torch.allclose(p.sum(-1), torch.ones(2)))
        (torch.Size([2, 3]), True)
    """

    def __init__(self, torso: MLPTorso | NatureTorso, n_actions: int) -> None:
        super().__init__()
        self.torso = torso
        self.head = nn.Linear(torso.out_dim, n_actions)

    def logits(self, obs: torch.Tensor) -> torch.Tensor:
        return self.head(self.torso(obs))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.softmax(self.logits(obs), dim=-1)


class QNetwork(nn.Module):
    """DQN head q(s): one output per action, optionally dueling.

    Example:
        >>> QNetwork(MLPTorso(6, 64), 3, dueling=True)(torch.zeros(5, 6)).shape
        torch.Size([5, 3])
    """

    def __init__(
        self, torso: MLPTorso | NatureTorso, n_actions: int, dueling: bool = False
    ) -> None:
        super().__init__()
        self.torso = torso
        self.dueling = dueling
        self.head = nn.Linear(torso.out_dim, n_actions)
        self.value = nn.Linear(torso.out_dim, 1) if dueling else None

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        h = self.torso(obs)
        q = self.head(h)
        if self.value is not None:
            q = self.value(h) + q - q.mean(dim=-1, keepdim=True)
        return q


class ExpectedCritic(nn.Module):
    """Q(s, p) = p . q(s): the surrogate Q of the theorem.

    Example:
        >>> critic = ExpectedCritic(MLPTorso(6, 64), 3)
        >>> obs = torch.randn(4, 6)
        >>> onehot = torch.eye(3)[[0, 1, 2, 0]]
        >>> q = critic.q_values(obs)
        >>> bool(torch.allclose(critic(obs, onehot), q[torch.arange(4), [0, 1, 2, 0]]))
        True
    """

    def __init__(
        self, torso: MLPTorso | NatureTorso, n_actions: int, dueling: bool = False
    ) -> None:
        super().__init__()
        self.q = QNetwork(torso, n_actions, dueling)

    def q_values(self, obs: torch.Tensor) -> torch.Tensor:
        return self.q(obs)

    def forward(self, obs: torch.Tensor, probs: torch.Tensor) -> torch.Tensor:
        return (self.q(obs) * probs).sum(dim=-1)

    def actor_objective(self, obs: torch.Tensor, probs: torch.Tensor) -> torch.Tensor:
        """Q(s, p) differentiable in ``probs`` only (no critic gradients are built)."""
        with torch.no_grad():
            q = self.q(obs)
        return (q * probs).sum(dim=-1)


class ConcatCritic(nn.Module):
    """The paper's critic: state embedding, merged with p, scalar output.

    ``merge_activation`` is applied after the merge layer: ``tanh`` (classic
    control) or ``relu`` (Atari); ``None`` is the literal linear form whose
    dQ/dp is the same in every state.

    Example:
        >>> critic = ConcatCritic(MLPTorso(6, 64), 3, hidden=64, merge_activation="tanh")
        >>> critic(torch.zeros(2, 6), torch.full((2, 3), 1 / 3)).shape
        torch.Size([2])
    """

    def __init__(
        self,
        torso: MLPTorso | NatureTorso,
        n_actions: int,
        hidden: int = 64,
        merge_activation: str | None = "tanh",
    ) -> None:
        super().__init__()
        if merge_activation not in ("tanh", "relu", None):
            raise ValueError(
                f"merge_activation must be 'tanh', 'relu' or None, got {merge_activation!r}"
            )
        self.torso = torso
        self.merge = nn.Linear(torso.out_dim + n_actions, hidden)
        self.out = nn.Linear(hidden, 1)
        self.merge_activation = merge_activation

    def _act(self, x: torch.Tensor) -> torch.Tensor:
        if self.merge_activation == "tanh":
            return torch.tanh(x)
        if self.merge_activation == "relu":
            return F.relu(x)
        return x

    def forward(self, obs: torch.Tensor, probs: torch.Tensor) -> torch.Tensor:
        h = self._act(self.merge(torch.cat((self.torso(obs), probs), dim=-1)))
        return self.out(h).squeeze(-1)

    def actor_objective(self, obs: torch.Tensor, probs: torch.Tensor) -> torch.Tensor:
        """Q(s, p) differentiable in ``probs`` only (critic parameters detached)."""
        with torch.no_grad():
            emb = self.torso(obs)
        x = torch.cat((emb, probs), dim=-1)
        h = self._act(F.linear(x, self.merge.weight.detach(), self.merge.bias.detach()))
        return F.linear(h, self.out.weight.detach(), self.out.bias.detach()).squeeze(-1)


Critic = ExpectedCritic | ConcatCritic


def make_critic(
    kind: str, obs_space: gym.Space[object], n_actions: int, hidden: int
) -> ExpectedCritic | ConcatCritic:
    """Build the critic named ``kind`` (``expected``, ``concat``, ``concat-linear``).

    Example:
        >>> space = gym.spaces.Box(-1, 1, (6,), np.float32)
        >>> type(make_critic("concat", space, 3, 64)).__name__
        'ConcatCritic'
    """
    torso = make_torso(obs_space, hidden)
    if kind == "expected":
        return ExpectedCritic(torso, n_actions)
    if kind in ("concat", "concat-linear"):
        if kind == "concat-linear":
            act = None
        else:
            act = "relu" if isinstance(torso, NatureTorso) else "tanh"
        return ConcatCritic(torso, n_actions, hidden, act)
    raise ValueError(f"unknown critic {kind!r}; expected 'expected', 'concat' or 'concat-linear'")


class NumpyMLPHead:
    """Zero-copy NumPy forward pass of an MLP-torso network for acting.

    Batch-1 forward passes in PyTorch cost tens of microseconds of dispatch;
    this reads the parameters through NumPy views that share memory with the
    torch tensors (so optimiser steps are seen at once) and runs
    ``head(tanh(W x + b))`` in a few microseconds.

    Example:
        >>> net = QNetwork(MLPTorso(6, 64), 3)
        >>> fast = NumpyMLPHead(net.torso.fc, net.head)
        >>> x = np.ones(6, dtype=np.float32)
        >>> bool(np.allclose(fast(x), net(torch.from_numpy(x)).detach().numpy(), atol=1e-5))
        True
    """

    def __init__(self, fc: nn.Linear, head: nn.Linear) -> None:
        self.w1 = fc.weight.detach().numpy()
        self.b1 = fc.bias.detach().numpy()
        self.w2 = head.weight.detach().numpy()
        self.b2 = head.bias.detach().numpy()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        h = np.tanh(self.w1 @ obs.reshape(-1) + self.b1)
        out: np.ndarray = self.w2 @ h + self.b2
        return out


def hard_update(target: nn.Module, source: nn.Module, tau: float = 1.0) -> None:
    """Copy (``tau`` = 1) or Polyak-average ``source``'s parameters into ``target``.

    Example:
        >>> a, b = nn.Linear(2, 2), nn.Linear(2, 2)
        >>> hard_update(a, b)
        >>> bool(torch.equal(a.weight, b.weight))
        True
    """
    with torch.no_grad():
        tp = list(target.parameters())
        sp = list(source.parameters())
        if tau >= 1.0:
            torch._foreach_copy_(tp, sp)
        else:
            torch._foreach_lerp_(tp, sp, tau)


__all__ = [
    "Actor",
    "ConcatCritic",
    "ExpectedCritic",
    "MLPTorso",
    "NatureTorso",
    "NumpyMLPHead",
    "QNetwork",
    "hard_update",
    "is_image_space",
    "make_critic",
    "make_torso",
]
