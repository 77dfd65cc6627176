"""One optimiser step as a function of tensors, the same eager and in one compiled graph.

The gradient comes from ``torch.func`` (no ``.grad``), the step from torch.optim's own
functional ``adam`` / ``rmsprop`` on ``optimizer.state``, so ``state_dict()`` is what
``optimizer.step()`` would leave.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch
from torch.optim.adam import adam
from torch.optim.rmsprop import rmsprop

from agents.ensemble import clip_grad_norm_per_seed

#: A loss over a parameter dict: ``params -> (loss summed over seeds, what the caller wants back)``.
LossFn = Callable[[dict[str, torch.Tensor]], tuple[torch.Tensor, Any]]
#: An optimiser step: ``(optimizer, parameters, their gradients) -> None``, in place.
OptimizerStep = Callable[[torch.optim.Optimizer, list[torch.Tensor], list[torch.Tensor]], None]
#: The param-group options that torch's functional ``adam`` and ``rmsprop`` both take.
_SHARED_OPTIONS = "foreach capturable differentiable maximize lr eps weight_decay".split()


def prepare_state(optimizer: torch.optim.Optimizer) -> None:
    """Create ``optimizer``'s per-parameter state now, as its first ``step()`` would.

    Example:
        >>> p = torch.nn.Parameter(torch.zeros(2, 3))
        >>> opt = torch.optim.Adam([p])
        >>> prepare_state(opt)
        >>> sorted(opt.state[p]), p.grad is None
        (['exp_avg', 'exp_avg_sq', 'step'], True)
    """
    params = [p for group in optimizer.param_groups for p in group["params"]]
    missing = [p for p in params if not optimizer.state.get(p)]
    if missing:
        # torch.optim builds its state lazily inside step(), in _init_group, and only
        # for parameters with a gradient: zero gradients stand in for one, once.
        for p in missing:
            p.grad = torch.zeros_like(p)
        for group in optimizer.param_groups:
            optimizer._init_group(group, *([] for _ in range(6)))  # type: ignore[attr-defined]
        for p in missing:
            p.grad = None
    if any(p.is_cuda for p in params):  # CUDA graphs keep these tensors at fixed addresses
        for state in optimizer.state.values():
            for t in state.values():
                torch._dynamo.mark_static_address(t)


def optimizer_step(
    optimizer: torch.optim.Optimizer, params: list[torch.Tensor], grads: list[torch.Tensor]
) -> None:
    """``optimizer``'s update (Adam or RMSprop, one param group, :func:`prepare_state`'d).

    Compiled, the fused Adam kernel (Dynamo does not trace it) gives way to the unfused one.

    Example:
        >>> p = torch.nn.Parameter(torch.zeros(2))
        >>> opt = torch.optim.Adam([p], lr=0.1)
        >>> prepare_state(opt)
        >>> with torch.no_grad():
        ...     optimizer_step(opt, [p], [torch.tensor([1.0, -1.0])])
        >>> [round(x, 4) for x in p.tolist()], int(opt.state[p]["step"])
        ([-0.1, 0.1], 1)
    """
    (group,) = optimizer.param_groups
    state = [optimizer.state[p] for p in params]
    kw = {key: group[key] for key in _SHARED_OPTIONS}

    def buffers(*names: str) -> list[list[torch.Tensor]]:
        # torch creates an optional buffer (max_exp_avg_sq, grad_avg, ...) only when in use
        return [[s[name] for s in state] if name in state[0] else [] for name in names]

    if isinstance(optimizer, torch.optim.Adam):
        kw.update({key: group[key] for key in ("amsgrad", "decoupled_weight_decay")})
        kw.update(beta1=group["betas"][0], beta2=group["betas"][1])
        kw["fused"] = group["fused"] and not torch.compiler.is_compiling()
        avg, avg_sq, max_avg_sq, steps = buffers("exp_avg", "exp_avg_sq", "max_exp_avg_sq", "step")
        adam(params, grads, avg, avg_sq, max_avg_sq, steps, **kw)
    elif isinstance(optimizer, torch.optim.RMSprop):
        kw.update({key: group[key] for key in ("alpha", "momentum", "centered")})
        sq_avg, avg, momentum, steps = buffers("square_avg", "grad_avg", "momentum_buffer", "step")
        rmsprop(params, grads, sq_avg, avg, momentum, steps, **kw)
    else:
        raise TypeError(f"expected a torch.optim.Adam or RMSprop, got {type(optimizer).__name__}")


def descend(
    optimizer: torch.optim.Optimizer,
    module: torch.nn.Module,
    loss_fn: LossFn,
    max_norm: float = 0.0,
    step: OptimizerStep = optimizer_step,
) -> Any:
    """One ``step`` of ``module``'s trainable parameters on ``loss_fn``; returns its second output.

    Only ``params`` (which ``loss_fn`` passes to ``functional_call``) get a gradient, so
    other networks the loss runs through stay fixed. ``max_norm`` > 0 clips it per seed.

    Example:
        >>> net = torch.nn.Linear(2, 1)
        >>> opt = torch.optim.Adam(net.parameters(), lr=0.1)
        >>> prepare_state(opt)
        >>> def loss_fn(params):
        ...     loss = (torch.func.functional_call(net, params, torch.ones(4, 2)) - 9).pow(2).sum()
        ...     return loss, loss
        >>> first = descend(opt, net, loss_fn)
        >>> bool(descend(opt, net, loss_fn) < first)
        True
    """
    params: dict[str, torch.Tensor] = {
        name: p for name, p in module.named_parameters() if p.requires_grad
    }
    grads, aux = torch.func.grad(loss_fn, has_aux=True)(params)
    flat = [grads[name] for name in params]
    if max_norm > 0:
        flat, _ = clip_grad_norm_per_seed(flat, max_norm)
    with torch.no_grad():  # the parameters and the state are updated in place
        step(optimizer, list(params.values()), flat)
    return aux
