"""Hand-derived NumPy gradients and Adam for the classic-control MLPs.

For the paper's 64-unit networks a PyTorch update is almost all dispatch
overhead: an autograd DQN step costs ~400 us on this machine, of which the
arithmetic is a few microseconds. This module computes the same updates with
hand-written backward passes in NumPy, on NumPy views of the torch parameters
(every module's parameters are re-homed into one flat tensor, so Adam is a few
vector operations). The torch modules stay the source of truth: checkpoints,
evaluation and the Atari path are unchanged, and ``tests/test_agents_fastmlp.py``
checks every update against autograd + ``torch.optim.Adam``.

It covers the one-hidden-layer tanh networks of :mod:`agents.networks`:
``Actor``, ``QNetwork`` (not dueling), ``ExpectedCritic`` and ``ConcatCritic``
(any merge activation) on an ``MLPTorso``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from agents.networks import Actor, ConcatCritic, ExpectedCritic, MLPTorso, QNetwork

F32 = np.float32


class FlatParams:
    """Re-home ``module``'s parameters into one contiguous tensor; NumPy views of it.

    After this, ``module`` computes exactly as before, ``flat`` (torch) and
    ``np`` (NumPy) share memory with all its parameters, and ``view(p)`` gives
    the NumPy view of parameter ``p``. ``grad`` is a flat NumPy gradient buffer
    with the same layout (``grad_view(p)``).

    Example:
        >>> net = nn.Linear(3, 2)
        >>> fp = FlatParams(net)
        >>> fp.np.size
        8
        >>> fp.view(net.weight)[0, 0] = 5.0
        >>> net.weight.detach()[0, 0].item()
        5.0
    """

    def __init__(self, module: nn.Module) -> None:
        params = list(module.parameters())
        total = sum(p.numel() for p in params)
        self.flat = torch.zeros(total, dtype=torch.float32)
        self._slices: dict[int, tuple[int, int, tuple[int, ...]]] = {}
        off = 0
        with torch.no_grad():
            for p in params:
                n = p.numel()
                self.flat[off : off + n].copy_(p.detach().reshape(-1))
                p.data = self.flat[off : off + n].view_as(p)
                self._slices[id(p)] = (off, n, tuple(p.shape))
                off += n
        self.np = self.flat.numpy()
        self.grad = np.zeros(total, dtype=F32)

    def view(self, p: torch.Tensor) -> np.ndarray:
        off, n, shape = self._slices[id(p)]
        return self.np[off : off + n].reshape(shape)

    def grad_view(self, p: torch.Tensor) -> np.ndarray:
        off, n, shape = self._slices[id(p)]
        return self.grad[off : off + n].reshape(shape)


class NumpyAdam:
    """``torch.optim.Adam`` (no weight decay, no amsgrad) on a flat NumPy parameter vector.

    Its state lives in torch tensors, so :meth:`state_dict` is checkpointable.

    Example:
        >>> w = np.zeros(3, np.float32)
        >>> opt = NumpyAdam(w, lr=0.1)
        >>> opt.step(np.array([1.0, -1.0, 0.0], np.float32))
        >>> [round(float(x), 4) for x in w]
        [-0.1, 0.1, 0.0]
    """

    def __init__(
        self,
        params: np.ndarray,
        lr: float,
        betas: tuple[float, float] = (0.9, 0.999),
        eps: float = 1e-8,
        grad_clip: float = 0.0,
    ) -> None:
        self.params = params
        self.lr, self.b1, self.b2, self.eps = float(lr), betas[0], betas[1], float(eps)
        self.grad_clip = float(grad_clip)
        self.m_t = torch.zeros(params.size, dtype=torch.float32)
        self.v_t = torch.zeros(params.size, dtype=torch.float32)
        self.m, self.v = self.m_t.numpy(), self.v_t.numpy()
        self.t = 0
        self._tmp = np.zeros_like(params)

    def step(self, grad: np.ndarray) -> None:
        if self.grad_clip > 0:
            norm = float(np.sqrt(np.dot(grad, grad)))
            coef = self.grad_clip / (norm + 1e-6)
            if coef < 1.0:
                grad = grad * F32(coef)
        self.t += 1
        b1, b2 = self.b1, self.b2
        m, v, tmp = self.m, self.v, self._tmp
        m *= F32(b1)
        m += F32(1.0 - b1) * grad
        v *= F32(b2)
        np.multiply(grad, grad, out=tmp)
        tmp *= F32(1.0 - b2)
        v += tmp
        bias1 = 1.0 - b1**self.t
        bias2_sqrt = (1.0 - b2**self.t) ** 0.5
        np.sqrt(v, out=tmp)
        tmp /= F32(bias2_sqrt)
        tmp += F32(self.eps)
        np.divide(m, tmp, out=tmp)
        tmp *= F32(self.lr / bias1)
        self.params -= tmp

    def state_dict(self) -> dict[str, Any]:
        return {"t": self.t, "m": self.m_t.clone(), "v": self.v_t.clone()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.t = int(state["t"])
        self.m_t.copy_(state["m"])
        self.v_t.copy_(state["v"])


def supports(module: nn.Module) -> bool:
    """Whether ``module`` is one of the MLP networks this module can update.

    Example:
        >>> supports(QNetwork(MLPTorso(4, 8), 2)), supports(QNetwork(MLPTorso(4, 8), 2, True))
        (True, False)
    """
    if isinstance(module, Actor):
        return isinstance(module.torso, MLPTorso)
    if isinstance(module, QNetwork):
        return isinstance(module.torso, MLPTorso) and module.value is None
    if isinstance(module, ExpectedCritic):
        return supports(module.q)
    if isinstance(module, ConcatCritic):
        return isinstance(module.torso, MLPTorso)
    return False


class TwoLayer:
    """``out = W2 tanh(W1 x + b1) + b2`` (Actor logits or QNetwork q) on flat views.

    Example:
        >>> net = QNetwork(MLPTorso(4, 8), 2)
        >>> fp = FlatParams(net)
        >>> x = np.ones((3, 4), np.float32)
        >>> h, q = TwoLayer(net.torso.fc, net.head, fp).forward(x)
        >>> bool(np.allclose(q, net(torch.from_numpy(x)).detach().numpy(), atol=1e-6))
        True
    """

    def __init__(self, fc: nn.Linear, head: nn.Linear, fp: FlatParams) -> None:
        self.w1, self.b1 = fp.view(fc.weight), fp.view(fc.bias)
        self.w2, self.b2 = fp.view(head.weight), fp.view(head.bias)
        self.gw1, self.gb1 = fp.grad_view(fc.weight), fp.grad_view(fc.bias)
        self.gw2, self.gb2 = fp.grad_view(head.weight), fp.grad_view(head.bias)

    def forward(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        h = np.tanh(x @ self.w1.T + self.b1)
        return h, h @ self.w2.T + self.b2

    def backward(self, x: np.ndarray, h: np.ndarray, dout: np.ndarray) -> None:
        """Write d loss / d params into the flat gradient buffer."""
        np.matmul(dout.T, h, out=self.gw2)
        np.sum(dout, axis=0, out=self.gb2)
        dpre = dout @ self.w2
        dpre *= 1.0 - h * h
        np.matmul(dpre.T, x, out=self.gw1)
        np.sum(dpre, axis=0, out=self.gb1)


class ConcatNet:
    """The concat critic: ``out(act(merge([tanh(fc s), p])))`` on flat views.

    Example:
        >>> critic = ConcatCritic(MLPTorso(4, 8), 2, hidden=8)
        >>> s, p = np.ones((3, 4), np.float32), np.full((3, 2), 0.5, np.float32)
        >>> _, q = ConcatNet(critic, FlatParams(critic)).forward(s, p)
        >>> ref = critic(torch.from_numpy(s), torch.from_numpy(p)).detach().numpy()
        >>> bool(np.allclose(q, ref, atol=1e-6))
        True
    """

    def __init__(self, critic: ConcatCritic, fp: FlatParams) -> None:
        fc, merge, out = critic.torso.fc, critic.merge, critic.out
        self.we, self.be = fp.view(fc.weight), fp.view(fc.bias)
        self.wm, self.bm = fp.view(merge.weight), fp.view(merge.bias)
        self.wo, self.bo = fp.view(out.weight), fp.view(out.bias)
        self.gwe, self.gbe = fp.grad_view(fc.weight), fp.grad_view(fc.bias)
        self.gwm, self.gbm = fp.grad_view(merge.weight), fp.grad_view(merge.bias)
        self.gwo, self.gbo = fp.grad_view(out.weight), fp.grad_view(out.bias)
        self.emb = self.we.shape[0]
        self.act = critic.merge_activation

    def forward(self, s: np.ndarray, p: np.ndarray) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
        e = np.tanh(s @ self.we.T + self.be)
        x = np.concatenate((e, p), axis=1)
        pre = x @ self.wm.T + self.bm
        if self.act == "tanh":
            h = np.tanh(pre)
        elif self.act == "relu":
            h = np.maximum(pre, 0)
        else:
            h = pre
        q = (h @ self.wo.T + self.bo)[:, 0]
        return (e, x, h, pre), q

    def _dpre(self, cache: tuple[np.ndarray, ...], dq: np.ndarray) -> np.ndarray:
        _, _, h, pre = cache
        dh = dq[:, None] * self.wo  # (B, hidden)
        if self.act == "tanh":
            dh *= 1.0 - h * h
        elif self.act == "relu":
            dh *= pre > 0
        return dh

    def backward_params(self, s: np.ndarray, cache: tuple[np.ndarray, ...], dq: np.ndarray) -> None:
        e, x, h, _ = cache
        np.matmul(dq[None, :], h, out=self.gwo)
        self.gbo[0] = dq.sum()
        dpre = self._dpre(cache, dq)
        np.matmul(dpre.T, x, out=self.gwm)
        np.sum(dpre, axis=0, out=self.gbm)
        de = dpre @ self.wm[:, : self.emb]
        de *= 1.0 - e * e
        np.matmul(de.T, s, out=self.gwe)
        np.sum(de, axis=0, out=self.gbe)

    def grad_p(self, cache: tuple[np.ndarray, ...], dq: np.ndarray) -> np.ndarray:
        """d (sum_i dq_i Q_i) / d p with the parameters held fixed."""
        dpre = self._dpre(cache, dq)
        out: np.ndarray = dpre @ self.wm[:, self.emb :]
        return out


def softmax(z: np.ndarray) -> np.ndarray:
    """Row-wise softmax.

    Example:
        >>> softmax(np.zeros((1, 4))).tolist()
        [[0.25, 0.25, 0.25, 0.25]]
    """
    e = np.exp(z - z.max(axis=-1, keepdims=True))
    out: np.ndarray = e / e.sum(axis=-1, keepdims=True)
    return out


def loss_and_grad(q: np.ndarray, target: np.ndarray, huber: bool) -> tuple[float, np.ndarray]:
    """Mean MSE or Huber (beta 1) loss and its gradient with respect to ``q``.

    Example:
        >>> loss, g = loss_and_grad(np.array([0.0, 3.0]), np.zeros(2), huber=True)
        >>> loss, g.tolist()
        (1.25, [0.0, 0.5])
    """
    d = q - target
    n = d.shape[0]
    if huber:
        a = np.abs(d)
        loss = float(np.where(a < 1.0, 0.5 * d * d, a - 0.5).mean())
        return loss, np.clip(d, -1.0, 1.0) / n
    return float(np.dot(d, d) / n), d * (2.0 / n)


__all__ = [
    "ConcatNet",
    "FlatParams",
    "NumpyAdam",
    "TwoLayer",
    "loss_and_grad",
    "softmax",
    "supports",
]
