"""Networks: the critics' shapes and gradients, the literal-concat defect, fast heads."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents.networks import (
    Actor,
    ConcatCritic,
    ExpectedCritic,
    MLPTorso,
    NatureTorso,
    NumpyMLPHead,
    QNetwork,
    hard_update,
    is_image_space,
    make_critic,
    make_torso,
)

OBS = gym.spaces.Box(-1.0, 1.0, (6,), np.float32)
FRAMES = gym.spaces.Box(0, 255, (4, 84, 84), np.uint8)


def _dq_dp(critic, obs, p):
    p = p.clone().requires_grad_(True)
    critic(obs, p).sum().backward()
    return p.grad


def test_literal_concat_critic_has_the_same_dq_dp_in_every_state():
    """Read literally, the paper's critic is Q = f(s) + c . p: the actor gradient ignores s."""
    torch.manual_seed(0)
    critic = make_critic("concat-linear", OBS, 3, 64)
    obs = torch.randn(50, 6) * 3
    p = torch.softmax(torch.randn(50, 3), -1)
    grads = _dq_dp(critic, obs, p)
    assert torch.allclose(grads, grads[0].expand_as(grads), atol=1e-5)
    # and Q(s, p) - Q(s, p') is the same in every state: it cannot prefer different actions
    e0, e1 = torch.eye(3)[[0]].expand(50, 3), torch.eye(3)[[1]].expand(50, 3)
    gap = critic(obs, e0) - critic(obs, e1)
    assert torch.allclose(gap, gap[0].expand_as(gap), atol=1e-5)


@pytest.mark.parametrize("kind", ["concat", "expected"])
def test_fixed_critics_have_state_dependent_dq_dp(kind):
    torch.manual_seed(0)
    critic = make_critic(kind, OBS, 3, 64)
    obs = torch.randn(50, 6) * 3
    p = torch.softmax(torch.randn(50, 3), -1)
    grads = _dq_dp(critic, obs, p)
    assert (grads - grads[0]).abs().max() > 1e-2


def test_expected_critic_is_linear_in_p_with_gradient_q_of_s():
    torch.manual_seed(0)
    critic = ExpectedCritic(MLPTorso(6, 64), 3)
    obs = torch.randn(8, 6)
    p = torch.softmax(torch.randn(8, 3), -1)
    q = critic.q_values(obs)
    assert torch.allclose(critic(obs, p), (p * q).sum(-1))
    assert torch.allclose(_dq_dp(critic, obs, p), q.detach())
    assert torch.allclose(critic(obs, torch.eye(3)[[2] * 8]), q[:, 2])


@pytest.mark.parametrize("kind", ["expected", "concat", "concat-linear"])
def test_actor_objective_matches_forward_and_builds_no_critic_gradients(kind):
    torch.manual_seed(0)
    critic = make_critic(kind, OBS, 3, 64)
    obs = torch.randn(8, 6)
    p = torch.softmax(torch.randn(8, 3), -1).requires_grad_(True)
    value = critic.actor_objective(obs, p)
    assert torch.allclose(value, critic(obs, p))
    value.sum().backward()
    assert p.grad is not None
    assert all(w.grad is None for w in critic.parameters())


def test_concat_critic_merge_activation_and_errors():
    assert make_critic("concat", OBS, 3, 64).merge_activation == "tanh"
    assert make_critic("concat", FRAMES, 3, 32).merge_activation == "relu"
    assert make_critic("concat-linear", OBS, 3, 64).merge_activation is None
    with pytest.raises(ValueError, match="unknown critic 'bogus'"):
        make_critic("bogus", OBS, 3, 64)
    with pytest.raises(ValueError, match="merge_activation must be"):
        ConcatCritic(MLPTorso(6, 8), 3, 8, merge_activation="sigmoid")


def test_actor_outputs_a_probability_vector():
    actor = Actor(MLPTorso(6, 64), 4)
    p = actor(torch.randn(10, 6) * 10)
    assert p.shape == (10, 4)
    assert torch.all(p >= 0)
    assert torch.allclose(p.sum(-1), torch.ones(10))


def test_torsos_and_image_detection():
    assert is_image_space(FRAMES) and not is_image_space(OBS)
    assert isinstance(make_torso(FRAMES, 512), NatureTorso)
    assert isinstance(make_torso(OBS, 64), MLPTorso)
    out = make_torso(FRAMES, 512)(torch.full((2, 4, 84, 84), 255, dtype=torch.uint8))
    assert out.shape == (2, 512)
    with pytest.raises(TypeError, match="expected a Box observation space"):
        make_torso(gym.spaces.Discrete(3), 64)


def test_dueling_head_mean_advantage_is_zero_offset():
    torch.manual_seed(0)
    net = QNetwork(MLPTorso(6, 16), 3, dueling=True)
    obs = torch.randn(5, 6)
    h = net.torso(obs)
    assert torch.allclose(net(obs).mean(-1), net.value(h).squeeze(-1), atol=1e-6)


def test_numpy_head_tracks_parameter_updates():
    torch.manual_seed(0)
    net = QNetwork(MLPTorso(6, 64), 3)
    fast = NumpyMLPHead(net.torso.fc, net.head)
    opt = torch.optim.Adam(net.parameters(), lr=0.1, fused=True)
    x = np.linspace(-1, 1, 6).astype(np.float32)
    before = fast(x).copy()
    net(torch.randn(4, 6)).sum().backward()
    opt.step()
    after = fast(x)
    assert not np.allclose(before, after)
    ref = net(torch.from_numpy(x)).detach().numpy()
    np.testing.assert_allclose(after, ref, atol=1e-5)


def test_hard_and_soft_target_updates():
    a, b = torch.nn.Linear(3, 3), torch.nn.Linear(3, 3)
    w_a = a.weight.detach().clone()
    hard_update(a, b, tau=0.5)
    assert torch.allclose(a.weight, 0.5 * w_a + 0.5 * b.weight)
    hard_update(a, b)
    assert torch.equal(a.weight, b.weight)
