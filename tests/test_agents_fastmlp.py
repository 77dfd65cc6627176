"""The NumPy fast path computes the same updates as autograd + torch.optim.Adam."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents.config import DQNConfig, PSADPGConfig
from agents.dqn import DQN
from agents.fastmlp import NumpyAdam, loss_and_grad, softmax
from agents.psadpg import PSADPG
from agents.replay import ReplayBuffer

SPACE = gym.spaces.Box(-1.0, 1.0, (6,), np.float32)


def _buffer(action_kind, seed=0):
    rng = np.random.default_rng(seed)
    shape, dtype = ((3,), np.float32) if action_kind != "index" else ((), np.int64)
    buf = ReplayBuffer(200, (6,), shape, gamma=0.99, action_dtype=dtype, seed=seed)
    for i in range(200):
        if action_kind == "index":
            a = i % 3
        elif action_kind == "onehot":
            a = np.eye(3, dtype=np.float32)[i % 3]
        else:
            a = rng.dirichlet(np.ones(3)).astype(np.float32)
        buf.add(rng.normal(size=6), a, rng.normal(), rng.normal(size=6), i % 7 == 0, False)
    return buf


def _params(agent):
    return {k: [p.detach().clone() for p in m.parameters()] for k, m in agent.modules.items()}


def _compare(fast, slow, buf, steps=25, target_every=10):
    for t in range(steps):
        batch = buf.sample(32)
        lf, af = fast.update(batch)
        ls, as_ = slow.update(batch)
        assert lf == pytest.approx(ls, rel=2e-4, abs=1e-5)
        if af is not None:
            assert af == pytest.approx(as_, rel=2e-4, abs=1e-5)
        if t % target_every == target_every - 1:
            fast.sync_target()
            slow.sync_target()
    pf, ps = _params(fast), _params(slow)
    for k in pf:
        for a, b in zip(pf[k], ps[k], strict=True):
            torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("double", [False, True])
@pytest.mark.parametrize("loss", ["huber", "mse"])
def test_dqn_fast_path_matches_autograd(double, loss):
    kw = {"double": double, "loss": loss, "lr": 1e-3, "grad_clip": 0.5 if double else 0.0}
    fast = DQN(DQNConfig(fast=True, **kw), SPACE, 3)
    slow = DQN(DQNConfig(fast=False, **kw), SPACE, 3)
    assert fast.fast and not slow.fast
    _compare(fast, slow, _buffer("index"))


@pytest.mark.parametrize("critic", ["expected", "concat", "concat-linear"])
@pytest.mark.parametrize("store", ["onehot", "probs"])
def test_psadpg_fast_path_matches_autograd(critic, store):
    kw = {"critic": critic, "lr": 1e-3, "loss": "mse" if store == "onehot" else "huber"}
    fast = PSADPG(PSADPGConfig(fast=True, **kw), SPACE, 3)
    slow = PSADPG(PSADPGConfig(fast=False, **kw), SPACE, 3)
    assert fast.fast and not slow.fast
    _compare(fast, slow, _buffer(store))


def test_fast_path_falls_back_where_unsupported():
    assert not DQN(DQNConfig(dueling=True), SPACE, 3).fast


def test_fast_agents_act_on_the_updated_parameters():
    agent = DQN(DQNConfig(lr=0.05), SPACE, 3)
    obs = np.ones(6, np.float32)
    before = agent.q_values(obs).copy()
    agent.update(_buffer("index").sample(32))
    after = agent.q_values(obs)
    assert not np.allclose(before, after)
    with torch.no_grad():
        np.testing.assert_allclose(after, agent.q(torch.from_numpy(obs)).numpy(), atol=1e-5)


def test_numpy_adam_matches_torch_adam():
    torch.manual_seed(0)
    w = torch.randn(10)
    ref = w.clone().requires_grad_(True)
    opt = torch.optim.Adam([ref], lr=0.01)
    mine = w.numpy().copy()
    adam = NumpyAdam(mine, lr=0.01)
    for _ in range(20):
        g = torch.randn(10)
        ref.grad = g.clone()
        opt.step()
        adam.step(g.numpy())
    np.testing.assert_allclose(mine, ref.detach().numpy(), rtol=1e-5, atol=1e-6)
    state = adam.state_dict()
    other = NumpyAdam(np.zeros(10, np.float32), lr=0.01)
    other.load_state_dict(state)
    assert other.t == 20 and np.array_equal(other.m, adam.m)


def test_loss_and_softmax_helpers():
    q, t = np.array([0.0, 0.5, -3.0], np.float32), np.zeros(3, np.float32)
    qt = torch.tensor(q, requires_grad=True)
    torch.nn.functional.smooth_l1_loss(qt, torch.tensor(t)).backward()
    loss, grad = loss_and_grad(q, t, huber=True)
    np.testing.assert_allclose(grad, qt.grad.numpy(), rtol=1e-6)
    assert softmax(np.array([[1000.0, 1000.0]])).tolist() == [[0.5, 0.5]]
