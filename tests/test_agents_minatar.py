"""MinAtar: env ids and layout, the preset, RMSProp, ICL (agents and SB3), a smoke training."""

import importlib.metadata
import json
import pickle

import gymnasium as gym
import numpy as np
import pytest
import torch
from torch.func import functional_call

pytest.importorskip("minatar")

from agents.config import make_config, minatar_overrides  # noqa: E402
from agents.envs import ChannelFirst, is_minatar, make_task_env  # noqa: E402
from agents.loop import Trainer, make_agent, make_replay  # noqa: E402
from agents.networks import MINATAR_CONV  # noqa: E402
from agents.psadpg import PSADPG  # noqa: E402
from agents.train import main, resolve_config  # noqa: E402

GAMES = ("Asterix", "Breakout", "Freeway", "Seaquest", "SpaceInvaders")


@pytest.mark.parametrize("game", GAMES)
def test_minatar_ids_build_channel_first_bool_grids(game):
    env_id = f"MinAtar/{game}-v1"
    assert is_minatar(env_id)
    env = make_task_env(env_id)
    raw = env.unwrapped.game.state()  # (10, 10, C), channel last
    obs, _ = env.reset(seed=3)
    c = raw.shape[-1]
    assert env.observation_space.shape == (c, 10, 10) and env.observation_space.dtype == np.bool_
    assert obs.shape == (c, 10, 10) and obs.dtype == np.bool_
    np.testing.assert_array_equal(obs, np.moveaxis(env.unwrapped.game.state(), -1, 0))
    assert env.observation_space.contains(obs)


def test_channel_first_env_pickles_mid_episode_and_continues_identically():
    env = make_task_env("MinAtar/Breakout-v1")
    env.reset(seed=0)
    for _ in range(5):
        env.step(1)
    twin = pickle.loads(pickle.dumps(env))
    assert isinstance(twin, ChannelFirst)
    for a in (0, 2, 1, 1, 0, 2):
        o1, r1, t1, *_ = env.step(a)
        o2, r2, t2, *_ = twin.step(a)
        np.testing.assert_array_equal(o1, o2)
        assert (r1, t1) == (r2, t2)


def test_channel_first_refuses_flat_observations():
    with pytest.raises(TypeError, match="3-D Box"):
        ChannelFirst(gym.make("CartPole-v1"))


def test_missing_minatar_names_the_extra(monkeypatch):
    import sys

    from agents import envs

    monkeypatch.setitem(sys.modules, "minatar.gym", None)
    monkeypatch.setattr(gym, "registry", {k: v for k, v in gym.registry.items()})
    for key in [k for k in gym.registry if k.startswith("MinAtar/")]:
        del gym.registry[key]
    with pytest.raises(envs.EnvSpecError, match=r'pip install -e "\.\[minatar\]"'):
        envs.make_task_env("MinAtar/Breakout-v1")


@pytest.mark.parametrize("algo", ["dqn", "psadpg"])
def test_preset_applies_minatar_settings_unless_a_flag_sets_them(algo):
    cfg = resolve_config(algo, {"env_id": "MinAtar/Breakout-v1"})
    for name, value in minatar_overrides().items():
        assert getattr(cfg, name) == value, name
    assert (cfg.buffer_size, cfg.learning_starts, cfg.eps_end, cfg.lr) == (
        100_000,
        5_000,
        0.1,
        2.5e-4,
    )
    flagged = resolve_config(algo, {"env_id": "MinAtar/Breakout-v1", "batch_size": 8})
    assert flagged.batch_size == 8 and flagged.optimizer == "rmsprop"
    assert resolve_config(algo, {"env_id": "CartPole-v1"}).optimizer == "adam"


@pytest.mark.parametrize("algo", ["dqn", "psadpg"])
def test_minatar_networks_optimizer_and_compact_replay(algo):
    cfg = resolve_config(algo, {"env_id": "MinAtar/Breakout-v1", "buffer_size": 64})
    agent = make_agent(algo, cfg, [0, 1], make_task_env(cfg.env_id))
    net = agent.q if algo == "dqn" else agent.critic
    assert net.encoder.conv is not None and net.encoder.out_dim == 16 * 8 * 8
    assert MINATAR_CONV == ((16, 3, 1),) and net.fc.weight.shape[-1] == 128
    for opt in agent.optimizers.values():
        assert isinstance(opt, torch.optim.RMSprop)
        group = opt.param_groups[0]
        assert (group["alpha"], group["eps"], group["centered"], group["lr"]) == (
            0.95,
            0.01,
            True,
            2.5e-4,
        )
    replay = make_replay(agent, cfg)
    assert replay.buffers[0].obs.dtype == np.bool_ and replay.buffers[0].obs.nbytes == 64 * 400


def test_rmsprop_keeps_seeds_independent():
    """A seed's RMSProp trajectory in a batch of two equals the seed trained alone."""
    env = make_task_env("CartPole-v1")
    cfg = make_config("dqn", optimizer="rmsprop", lr=1e-3)
    pair = make_agent("dqn", cfg, [0, 1], env)
    alone = make_agent("dqn", cfg, [1], env)
    gen = torch.Generator().manual_seed(0)
    for _ in range(3):
        obs = torch.randn(1, 8, 4, generator=gen)
        target = torch.randn(1, 8, 2, generator=gen)
        for agent, x, y in (
            (pair, obs.repeat(2, 1, 1), target.repeat(2, 1, 1)),
            (alone, obs, target),
        ):

            def loss_fn(params, agent=agent, x=x, y=y):
                loss = (functional_call(agent.q, params, (x,)) - y).pow(2).mean((-1, -2))
                return loss.sum(), loss

            with torch.no_grad():
                agent.descend(agent.opt, agent.q, loss_fn)
    torch.testing.assert_close(pair.q.fc.weight[1], alone.q.fc.weight[0])


def test_icl_critic_inputs_lie_on_the_segment_with_uniform_weights():
    """ICL (DA-AC): the critic sees w * p + (1 - w) * onehot(a), w ~ U[0, 1] per transition."""
    space = gym.spaces.Box(-1, 1, (4,), np.float32)
    agent = PSADPG(make_config("psadpg", store="interpolated"), [0, 1], space, 3)
    p = np.array([[0.2, 0.5, 0.3], [0.6, 0.3, 0.1]], np.float32)
    stored = agent.stored_action(np.array([1, 0]), p)
    np.testing.assert_array_equal(stored[:, :3], np.eye(3, dtype=np.float32)[[1, 0]])
    np.testing.assert_array_equal(stored[:, 3:], p)
    b = 4000
    batch = torch.from_numpy(np.repeat(stored[:, None, :], b, axis=1))
    x = agent.critic_input(batch).numpy()
    onehot, probs = stored[:, None, :3], stored[:, None, 3:]
    # solve x = onehot + (1 - w) * (p - onehot) for w, per transition, and check it is one w
    w = 1.0 - (x - onehot)[..., 1] / (probs - onehot)[..., 1]
    np.testing.assert_allclose(x, onehot + (1 - w[..., None]) * (probs - onehot), atol=1e-6)
    np.testing.assert_allclose(x.sum(-1), 1.0, atol=1e-6)  # points of the simplex
    assert w.min() >= 0.0 and w.max() <= 1.0
    # uniform: Kolmogorov-Smirnov distance of b draws, bound at alpha = 1e-3
    for row in w:
        ks = np.abs(np.sort(row) - (np.arange(1, b + 1) - 0.5) / b).max()
        assert ks < 1.95 / np.sqrt(b)
    assert not np.allclose(w[0], w[1])  # each seed draws from its own generator
    # fresh draws at every update
    assert not np.allclose(agent.critic_input(batch).numpy(), x)


def test_icl_weights_come_from_the_seed_stream():
    space = gym.spaces.Box(-1, 1, (4,), np.float32)
    cfg = make_config("psadpg", store="interpolated")
    stored = torch.tensor([[[1.0, 0.0, 0.5, 0.5]] * 16])
    a = PSADPG(cfg, [7], space, 2).critic_input(stored)
    b = PSADPG(cfg, [3, 7], space, 2).critic_input(stored.repeat(2, 1, 1))
    torch.testing.assert_close(a[0], b[1])


def test_store_onehot_and_probs_feed_the_stored_vector_unchanged():
    space = gym.spaces.Box(-1, 1, (4,), np.float32)
    for store in ("onehot", "probs"):
        agent = PSADPG(make_config("psadpg", store=store), [0], space, 2)
        x = torch.rand(1, 5, 2)
        assert agent.critic_input(x) is x and agent.stored_action_shape() == (2,)


@pytest.mark.slow
def test_sb3_interpolated_buffer_trains_td3_on_segment_points():
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import TD3

    import saei
    from saei.integrations.sb3 import OneHotReplayBuffer

    env = saei.make("CartPole-v1")
    model = TD3(
        "MlpPolicy",
        env,
        replay_buffer_class=OneHotReplayBuffer,
        replay_buffer_kwargs={"critic_input": "interpolated", "icl_seed": 0},
        learning_starts=50,
        policy_kwargs={"net_arch": [8]},
        seed=0,
    )
    model.learn(120)
    buf = model.replay_buffer
    assert np.all(np.abs(buf.actions[:120, 0]) == 1.0)  # still the one-hots
    samples = buf.sample(256)
    x = samples.actions.numpy()
    # each sampled action is on the segment between the agent's action and a one-hot corner
    agent = buf.agent_actions[:120, 0]
    onehot = buf.actions[:120, 0]
    ok = 0
    for row in x:
        d = agent - onehot
        w = ((row - onehot) * d).sum(1) / np.maximum((d * d).sum(1), 1e-12)
        resid = np.abs(onehot + w[:, None] * d - row).max(1)
        ok += bool(np.any((resid < 1e-5) & (w >= -1e-6) & (w <= 1 + 1e-6)))
    assert ok == len(x)
    with pytest.raises(ValueError, match="critic_input"):
        OneHotReplayBuffer(8, env.observation_space, env.action_space, critic_input="probs")


@pytest.mark.slow
def test_minatar_smoke_training_both_algorithms_and_resume(tmp_path):
    """A few hundred steps of each learner, two seeds batched; resume extends the runs."""
    for algo, extra in (("dqn", []), ("psadpg", ["--store", "interpolated"])):
        args = [algo, "--env", "MinAtar/Breakout-v1", "--seeds", "0", "1", "--out", str(tmp_path)]
        args += ["--total-steps", "300", "--learning-starts", "100", "--no-progress", *extra]
        assert main(args) == 0
        for seed in (0, 1):
            run = tmp_path / f"{algo}-MinAtar-Breakout-v1-seed{seed}"
            summary = json.loads((run / "summary.json").read_text())
            assert summary["total_steps"] == 300 and summary["episodes"] > 0
            assert summary["config"]["optimizer"] == "rmsprop"
            # MinAtar has no __version__: read from its installed distribution
            assert summary["versions"]["minatar"] == importlib.metadata.version("minatar")
        resumed = [tmp_path / f"{algo}-MinAtar-Breakout-v1-seed{s}" for s in (0, 1)]
        trainer = Trainer(algo, None, resumed, resume=True, progress=False)
        trainer.cfg.total_steps = 400
        out = trainer.run()
        assert [s["total_steps"] for s in out] == [400, 400]
