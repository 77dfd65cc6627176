"""Layers with a leading seed axis: K independent networks held in one set of tensors.

Slice ``k`` of every parameter is seed ``k``'s network, initialised from its own generator
as if trained alone; inputs are ``(K, B, ...)``. A loss summed over seeds gives each slice
its own gradient, and elementwise optimisers keep the seeds independent. State-dict tensors
of rank >= 1 have the seed axis first (0-d ones, such as Adam's step, are shared).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

#: One initialisation generator per seed (:func:`torch_generator`), consumed in construction order.
Generators = Sequence[torch.Generator]


def torch_generator(seed: int, stream: int) -> torch.Generator:
    """A CPU generator for stream ``stream`` of ``seed`` (e.g. 0: actor, 1: critic).

    Example:
        >>> a = torch.rand(2, generator=torch_generator(0, 1))
        >>> bool(torch.equal(a, torch.rand(2, generator=torch_generator(0, 1))))
        True
    """
    state = np.random.SeedSequence([seed, stream]).generate_state(2, np.uint32)
    return torch.Generator().manual_seed(int(state[0]) << 32 | int(state[1]))


def _uniform(gens: Generators, shape: tuple[int, ...], bound: float) -> torch.Tensor:
    return torch.stack([(torch.rand(shape, generator=g) * 2 - 1) * bound for g in gens])


class EnsembleLinear(nn.Module):
    """K fully connected layers ``(K, B, in) -> (K, B, out)``, initialised like ``nn.Linear``.

    Example:
        >>> layer = EnsembleLinear([torch_generator(s, 0) for s in (0, 1)], 3, 4)
        >>> layer(torch.zeros(2, 5, 3)).shape
        torch.Size([2, 5, 4])
        >>> alone = EnsembleLinear([torch_generator(1, 0)], 3, 4)
        >>> bool(torch.equal(alone.weight[0], layer.weight[1]))
        True
    """

    def __init__(self, gens: Generators, in_features: int, out_features: int):
        super().__init__()
        bound = 1.0 / math.sqrt(in_features)
        self.weight = nn.Parameter(_uniform(gens, (in_features, out_features), bound))
        self.bias = nn.Parameter(_uniform(gens, (1, out_features), bound))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


class EnsembleConv2d(nn.Module):
    """K convolutions like ``nn.Conv2d`` as one grouped one, on ``(B, K * C, H, W)``.

    Example:
        >>> conv = EnsembleConv2d([torch_generator(s, 0) for s in (0, 1)], 4, 8, 3)
        >>> conv(torch.zeros(5, 2 * 4, 10, 10)).shape
        torch.Size([5, 16, 8, 8])
    """

    def __init__(
        self, gens: Generators, in_channels: int, out_channels: int, kernel: int, stride: int = 1
    ) -> None:
        super().__init__()
        bound = 1.0 / math.sqrt(in_channels * kernel * kernel)
        self.weight = nn.Parameter(
            _uniform(gens, (out_channels, in_channels, kernel, kernel), bound)
        )
        self.bias = nn.Parameter(_uniform(gens, (out_channels,), bound))
        self.k, self.stride = len(gens), stride

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.conv2d(
            x, self.weight.flatten(0, 1), self.bias.flatten(), self.stride, groups=self.k
        )


class EnsembleConvStack(nn.Module):
    """ReLU convolutions, ``(out_channels, kernel, stride)`` each, then flatten: ``(K, B, F)``.

    Example:
        >>> stack = EnsembleConvStack([torch_generator(0, 0)], 4, [(16, 3, 1)])
        >>> stack(torch.zeros(1, 2, 4, 10, 10)).shape
        torch.Size([1, 2, 1024])
    """

    def __init__(self, gens: Generators, channels: int, layers: Sequence[tuple[int, int, int]]):
        super().__init__()
        self.convs = nn.ModuleList()
        for out, kernel, stride in layers:
            self.convs.append(EnsembleConv2d(gens, channels, out, kernel, stride))
            channels = out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        k, b = x.shape[:2]
        h = x.transpose(0, 1).reshape(b, -1, *x.shape[3:])
        for conv in self.convs:
            h = F.relu(conv(h))
        return h.view(b, k, -1).transpose(0, 1)


def clip_grad_norm_per_seed(
    grads: Sequence[torch.Tensor], max_norm: float
) -> tuple[list[torch.Tensor], torch.Tensor]:
    """Each seed's gradient clipped to norm ``max_norm`` (``clip_grad_norm_`` per slice); the norms.

    Example:
        >>> grads = [torch.tensor([[3.0, 4.0, 0.0], [0.3, 0.4, 0.0]])]
        >>> clipped, norms = clip_grad_norm_per_seed(grads, 1.0)
        >>> norms.tolist(), [round(x, 4) for x in clipped[0].norm(dim=1).tolist()]
        ([5.0, 0.5], [1.0, 0.5])
    """
    norms = torch.stack([g.flatten(1).pow(2).sum(1) for g in grads]).sum(0).sqrt()
    scale = (max_norm / (norms + 1e-6)).clamp(max=1.0)
    return [g * scale.view(-1, *([1] * (g.dim() - 1))) for g in grads], norms


def seed_slice(state: Any, k: int) -> Any:
    """Seed ``k``'s part of a (nested) state dict: rank >= 1 tensors sliced to ``[k:k+1]``.

    Example:
        >>> part = seed_slice({"w": torch.arange(6.0).view(3, 2), "step": torch.tensor(7.0)}, 1)
        >>> part["w"].tolist(), float(part["step"])
        ([[2.0, 3.0]], 7.0)
    """
    if isinstance(state, torch.Tensor):
        return state[k : k + 1].clone() if state.dim() else state.clone()
    if isinstance(state, dict):
        return {key: seed_slice(value, k) for key, value in state.items()}
    if isinstance(state, list | tuple):
        return type(state)(seed_slice(value, k) for value in state)
    return state


def stack_seeds(states: Sequence[Any]) -> Any:
    """Inverse of :func:`seed_slice`; all but rank >= 1 tensors must agree, else ``ValueError``.

    Example:
        >>> a = {"w": torch.zeros(1, 2), "step": torch.tensor(3.0)}
        >>> stack_seeds([a, {"w": torch.ones(1, 2), "step": torch.tensor(3.0)}])["w"].tolist()
        [[0.0, 0.0], [1.0, 1.0]]
    """
    first = states[0]
    if isinstance(first, torch.Tensor):
        if first.dim():
            return torch.cat(list(states))
        if any(not torch.equal(s, first) for s in states):
            raise ValueError(f"seeds disagree on a shared value: {[float(s) for s in states]}")
        return first.clone()
    if isinstance(first, dict):
        if any(not isinstance(s, dict) or s.keys() != first.keys() for s in states):
            raise ValueError("seed states have different keys")
        return {key: stack_seeds([s[key] for s in states]) for key in first}
    if isinstance(first, list | tuple):
        return type(first)(stack_seeds(list(parts)) for parts in zip(*states, strict=True))
    if any(s != first for s in states):
        raise ValueError(f"seeds disagree on a shared value: {list(states)}")
    return first
