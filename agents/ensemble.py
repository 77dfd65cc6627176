"""Layers with a leading seed axis: K independent networks held in one set of tensors.

Every parameter of an ensemble layer has shape ``(K, ...)``: slice ``k`` is
the network of seed ``k``, initialised from that seed's own generator exactly
as if it were trained alone. Inputs are ``(K, batch, features)``, so one batched
matmul or grouped convolution runs all K networks; a loss summed over seeds
gives each slice exactly the gradient of its own loss, and Adam, being
elementwise, keeps the seeds independent (gradient clipping is done per seed by
:func:`clip_grad_norm_per_seed`).

Checkpoints are per seed (:func:`seed_slice`, :func:`stack_seeds`): every tensor
of rank >= 1 in a module's or optimiser's state dict has the seed axis first
(0-d ones, such as Adam's step count, are shared).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F


def torch_generator(seed: int, stream: int) -> torch.Generator:
    """A CPU generator for stream ``stream`` of ``seed`` (e.g. 0: actor, 1: critic).

    Streams of one seed and equal streams of other seeds never coincide.

    Example:
        >>> a = torch.rand(2, generator=torch_generator(0, 1))
        >>> bool(torch.equal(a, torch.rand(2, generator=torch_generator(0, 1))))
        True
    """
    state = np.random.SeedSequence([seed, stream]).generate_state(2, np.uint32)
    return torch.Generator().manual_seed(int(state[0]) << 32 | int(state[1]))


def _uniform(gens: Sequence[torch.Generator], shape: tuple[int, ...], bound: float) -> torch.Tensor:
    """One U(-bound, bound) draw of ``shape`` per generator, stacked on a new first axis."""
    return torch.stack([(torch.rand(shape, generator=g) * 2 - 1) * bound for g in gens])


class EnsembleLinear(nn.Module):
    """K fully connected layers: ``(K, B, in) -> (K, B, out)``.

    Initialised like ``torch.nn.Linear``, each slice from its own generator
    (``gens``, one per seed, consumed in construction order).

    Example:
        >>> gens = [torch_generator(s, 0) for s in (0, 1)]
        >>> layer = EnsembleLinear(gens, 3, 4)
        >>> layer(torch.zeros(2, 5, 3)).shape
        torch.Size([2, 5, 4])
        >>> alone = EnsembleLinear([torch_generator(1, 0)], 3, 4)
        >>> bool(torch.equal(alone.weight[0], layer.weight[1]))
        True
    """

    def __init__(self, gens: Sequence[torch.Generator], in_features: int, out_features: int):
        super().__init__()
        bound = 1.0 / math.sqrt(in_features)
        self.weight = nn.Parameter(_uniform(gens, (in_features, out_features), bound))
        self.bias = nn.Parameter(_uniform(gens, (1, out_features), bound))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


class EnsembleConv2d(nn.Module):
    """K convolutions as one grouped convolution over seed-major channels.

    Works on the layout ``(B, K * C, H, W)`` (seed k's channels are block k),
    which :class:`EnsembleConvStack` converts to and from; channels are per seed.
    Initialised like ``torch.nn.Conv2d``.

    Example:
        >>> conv = EnsembleConv2d([torch_generator(s, 0) for s in (0, 1)], 4, 8, 3)
        >>> conv(torch.zeros(5, 2 * 4, 10, 10)).shape
        torch.Size([5, 16, 8, 8])
    """

    def __init__(
        self,
        gens: Sequence[torch.Generator],
        in_channels: int,
        out_channels: int,
        kernel_size: int,
        stride: int = 1,
    ) -> None:
        super().__init__()
        bound = 1.0 / math.sqrt(in_channels * kernel_size * kernel_size)
        shape = (out_channels, in_channels, kernel_size, kernel_size)
        self.weight = nn.Parameter(_uniform(gens, shape, bound))
        self.bias = nn.Parameter(_uniform(gens, (out_channels,), bound))
        self.k = len(gens)
        self.stride = stride

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.conv2d(
            x, self.weight.flatten(0, 1), self.bias.flatten(), self.stride, groups=self.k
        )


class EnsembleConvStack(nn.Module):
    """ReLU convolutions then flatten: ``(K, B, C, H, W) -> (K, B, features)``.

    Args:
        layers: ``(out_channels, kernel_size, stride)`` per layer.

    Example:
        >>> stack = EnsembleConvStack([torch_generator(0, 0)], 4, [(16, 3, 1)])
        >>> stack(torch.zeros(1, 2, 4, 10, 10)).shape
        torch.Size([1, 2, 1024])
    """

    def __init__(
        self,
        gens: Sequence[torch.Generator],
        in_channels: int,
        layers: Sequence[tuple[int, int, int]],
    ) -> None:
        super().__init__()
        convs = []
        for out_channels, kernel, stride in layers:
            convs.append(EnsembleConv2d(gens, in_channels, out_channels, kernel, stride))
            in_channels = out_channels
        self.convs = nn.ModuleList(convs)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        k, b = x.shape[:2]
        h = x.transpose(0, 1).reshape(b, -1, *x.shape[3:])
        for conv in self.convs:
            h = F.relu(conv(h))
        return h.view(b, k, -1).transpose(0, 1)


def clip_grad_norm_per_seed(
    grads: Sequence[torch.Tensor], max_norm: float
) -> tuple[list[torch.Tensor], torch.Tensor]:
    """Each seed's gradient clipped to norm ``max_norm`` (as ``clip_grad_norm_`` does per network).

    Returns:
        The clipped gradients (new tensors) and the norms before clipping, shape ``(K,)``.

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
        >>> s = {"w": torch.arange(6.0).view(3, 2), "step": torch.tensor(7.0), "lr": 0.1}
        >>> part = seed_slice(s, 1)
        >>> part["w"].tolist(), float(part["step"]), part["lr"]
        ([[2.0, 3.0]], 7.0, 0.1)
    """
    if isinstance(state, torch.Tensor):
        return state[k : k + 1].clone() if state.dim() else state.clone()
    if isinstance(state, dict):
        return {key: seed_slice(value, k) for key, value in state.items()}
    if isinstance(state, list | tuple):
        return type(state)(seed_slice(value, k) for value in state)
    return state


def stack_seeds(states: Sequence[Any]) -> Any:
    """Inverse of :func:`seed_slice`: concatenate per-seed states along the seed axis.

    Everything that is not a rank >= 1 tensor must be equal across seeds.

    Raises:
        ValueError: the states differ in structure or in a shared value.

    Example:
        >>> a = {"w": torch.zeros(1, 2), "step": torch.tensor(3.0)}
        >>> b = {"w": torch.ones(1, 2), "step": torch.tensor(3.0)}
        >>> stack_seeds([a, b])["w"].tolist()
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


__all__ = [
    "EnsembleConv2d",
    "EnsembleConvStack",
    "EnsembleLinear",
    "clip_grad_norm_per_seed",
    "seed_slice",
    "stack_seeds",
    "torch_generator",
]
