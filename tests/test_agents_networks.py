"""Networks and ensemble layers: shapes, per-seed slices, the critics, the literal-concat defect."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents.config import CRITICS
from agents.ensemble import (
    EnsembleConv2d,
    EnsembleLinear,
    clip_grad_norm_per_seed,
    seed_slice,
    stack_seeds,
    torch_generator,
)
from agents.envs import ObservationSpaceError
from agents.networks import (
    Actor,
    ConcatCritic,
    Encoder,
    ExpectedCritic,
    QNetwork,
    conv_layers,
    is_image_space,
    make_critic,
    update_target,
)

OBS = gym.spaces.Box(-1.0, 1.0, (6,), np.float32)
FRAMES = gym.spaces.Box(0, 255, (4, 84, 84), np.uint8)
GRID = gym.spaces.Box(0.0, 1.0, (4, 10, 10), np.float32)


def gens(*seeds, stream=0):
    return [torch_generator(s, stream) for s in seeds]


def _dq_dp(critic, obs, p):
    p = p.clone().requires_grad_(True)
    critic(critic.encoder(obs), p).sum().backward()
    return p.grad


def test_literal_concat_critic_has_the_same_dq_dp_in_every_state():
    """Read literally, the paper's critic is Q = f(s) + c . p: the actor gradient ignores s."""
    critic = make_critic("concat-linear", gens(0), OBS, 64, 3)
    obs = torch.randn(1, 50, 6, generator=torch_generator(1, 9)) * 3
    p = torch.softmax(torch.randn(1, 50, 3, generator=torch_generator(2, 9)), -1)
    grads = _dq_dp(critic, obs, p)
    assert torch.allclose(grads, grads[:, :1].expand_as(grads), atol=1e-5)
    e0, e1 = torch.eye(3)[[0]].expand(1, 50, 3), torch.eye(3)[[1]].expand(1, 50, 3)
    f = critic.encoder(obs)
    gap = critic(f, e0) - critic(f, e1)
    assert torch.allclose(gap, gap[:, :1].expand_as(gap), atol=1e-5)


@pytest.mark.parametrize("kind", ["concat", "expected"])
def test_fixed_critics_have_state_dependent_dq_dp(kind):
    critic = make_critic(kind, gens(0), OBS, 64, 3)
    obs = torch.randn(1, 50, 6, generator=torch_generator(1, 9)) * 3
    p = torch.softmax(torch.randn(1, 50, 3, generator=torch_generator(2, 9)), -1)
    grads = _dq_dp(critic, obs, p)
    assert (grads - grads[:, :1]).abs().max() > 1e-2


def test_expected_critic_is_linear_in_p_with_gradient_q_of_s():
    critic = ExpectedCritic(gens(0), OBS, 64, 3)
    obs = torch.randn(1, 8, 6)
    p = torch.softmax(torch.randn(1, 8, 3), -1)
    q = critic.q(obs)
    f = critic.encoder(obs)
    assert torch.allclose(critic(f, p), (p * q).sum(-1))
    assert torch.allclose(_dq_dp(critic, obs, p), q.detach())


def test_concat_critic_merge_activation_and_errors():
    assert make_critic("concat", gens(0), OBS, 64, 3).merge_activation == "tanh"
    assert make_critic("concat", gens(0), FRAMES, 32, 3).merge_activation == "relu"
    assert make_critic("concat-linear", gens(0), OBS, 64, 3).merge_activation is None
    with pytest.raises(ValueError, match=r"unknown critic 'bogus'; expected one of \('expected'"):
        make_critic("bogus", gens(0), OBS, 64, 3)


@pytest.mark.parametrize("kind", CRITICS)
@pytest.mark.parametrize("space", [OBS, FRAMES], ids=["vector", "frames"])
def test_every_critic_kind_of_the_config_is_built(kind, space):
    critic = make_critic(kind, gens(0, 1), space, 8, 3)
    obs = torch.zeros(2, 5, *space.shape, dtype=torch.uint8 if space is FRAMES else torch.float32)
    assert critic(critic.encoder(obs), torch.full((2, 5, 3), 1 / 3)).shape == (2, 5)


def test_actor_outputs_a_probability_vector_per_seed():
    actor = Actor(gens(0, 1), 6, 64, 4, "tanh")
    p = actor(torch.randn(2, 10, 6) * 10)
    assert p.shape == (2, 10, 4)
    assert torch.all(p >= 0) and torch.allclose(p.sum(-1), torch.ones(2, 10))


def test_encoders_and_image_detection():
    assert is_image_space(FRAMES) and is_image_space(GRID) and not is_image_space(OBS)
    assert conv_layers((84, 84))[0] == (32, 8, 4) and conv_layers((10, 10)) == ((16, 3, 1),)
    nature = Encoder(gens(0, 1), FRAMES)
    out = nature(torch.full((2, 3, 4, 84, 84), 255, dtype=torch.uint8))
    assert out.shape == (2, 3, nature.out_dim) and nature.out_dim == 64 * 7 * 7
    minatar = Encoder(gens(0), GRID)
    assert minatar.out_dim == 16 * 8 * 8
    assert Encoder(gens(0), OBS).out_dim == 6
    with pytest.raises(ObservationSpaceError, match="expected a Box observation space"):
        Encoder(gens(0), gym.spaces.Discrete(3))


def test_frames_smaller_than_the_conv_kernels_are_refused():
    for shape in ((4, 2, 10), (4, 10, 2)):
        with pytest.raises(ObservationSpaceError, match="smaller than the 3x3 kernel"):
            Encoder(gens(0), gym.spaces.Box(0, 1, shape, np.float32))
    assert Encoder(gens(0), gym.spaces.Box(0, 1, (4, 3, 3), np.float32)).out_dim == 16
    assert Encoder(gens(0), gym.spaces.Box(0, 255, (4, 36, 36), np.uint8)).out_dim == 64


@pytest.mark.parametrize("space", [OBS, FRAMES, GRID], ids=["vector", "atari", "minatar"])
def test_each_seed_slice_is_the_network_of_that_seed_alone(space):
    batched = QNetwork(gens(3, 5, 8), space, 16, 3)
    alone = QNetwork(gens(5), space, 16, 3)
    for p, q in zip(alone.parameters(), batched.parameters(), strict=True):
        assert torch.equal(p[0], q[1])
    shape = space.shape
    x = torch.rand(3, 2, *shape) * (255 if space.dtype == np.uint8 else 1)
    x = x.to(torch.uint8) if space.dtype == np.uint8 else x
    torch.testing.assert_close(batched(x)[1], alone(x[1:2])[0], rtol=1e-5, atol=1e-6)


def test_ensemble_conv_groups_keep_the_seeds_apart():
    conv = EnsembleConv2d(gens(0, 1), 2, 3, 3)
    x = torch.randn(4, 2 * 2, 6, 6)
    y = conv(x)
    x2 = x.clone()
    x2[:, 2:] += 1.0  # change seed 1's input only
    y2 = conv(x2)
    assert torch.equal(y[:, :3], y2[:, :3]) and not torch.equal(y[:, 3:], y2[:, 3:])


def test_ensemble_linear_is_initialised_like_torch_linear():
    layer = EnsembleLinear(gens(*range(40)), 100, 50)
    bound = 1 / np.sqrt(100)
    w = layer.weight.detach()
    assert w.abs().max() <= bound and w.abs().max() > 0.99 * bound
    assert abs(float(w.mean())) < 0.01 and abs(float(w.var()) - bound**2 / 3) < 1e-4


def test_gradient_clipping_is_per_seed():
    grad = torch.tensor([[30.0, 40.0], [0.3, 0.4], [0.0, 0.0]])
    (clipped,), norms = clip_grad_norm_per_seed([grad], 5.0)
    torch.testing.assert_close(norms, torch.tensor([50.0, 0.5, 0.0]))
    torch.testing.assert_close(clipped, torch.tensor([[3.0, 4.0], [0.3, 0.4], [0.0, 0.0]]))


def test_seed_slices_stack_back_and_shared_values_must_agree():
    net = QNetwork(gens(0, 1, 2), OBS, 8, 3)
    opt = torch.optim.Adam(net.parameters(), fused=True)
    net(torch.randn(3, 4, 6)).sum().backward()
    opt.step()
    parts = [seed_slice(opt.state_dict(), k) for k in range(3)]
    restored = stack_seeds(parts)
    for a, b in zip(restored["state"].values(), opt.state_dict()["state"].values(), strict=True):
        assert all(torch.equal(a[key], b[key]) for key in a)
    parts[1]["state"][0]["step"] = parts[1]["state"][0]["step"] + 1
    with pytest.raises(ValueError, match="seeds disagree on a shared value"):
        stack_seeds(parts)
    with pytest.raises(ValueError, match="different keys"):
        stack_seeds([{"a": 1}, {"b": 1}])


def test_dueling_head_mean_advantage_is_zero_offset():
    net = QNetwork(gens(0), OBS, 16, 3, dueling=True)
    obs = torch.randn(1, 5, 6)
    h = torch.tanh(net.fc(net.encoder(obs)))
    assert torch.allclose(net(obs).mean(-1), net.value(h).squeeze(-1), atol=1e-6)


def test_hard_and_soft_target_updates():
    a, b = EnsembleLinear(gens(0), 3, 3), EnsembleLinear(gens(1), 3, 3)
    w_a = a.weight.detach().clone()
    update_target(a, b, tau=0.5)
    assert torch.allclose(a.weight, 0.5 * w_a + 0.5 * b.weight)
    update_target(a, b)
    assert torch.equal(a.weight, b.weight)


def test_concat_critic_output_shape():
    critic = ConcatCritic(gens(0, 1), OBS, 8, 3, "tanh")
    assert critic(critic.encoder(torch.zeros(2, 5, 6)), torch.full((2, 5, 3), 1 / 3)).shape == (
        2,
        5,
    )
