"""PSADPG and DQN: acting, what is stored, the update targets."""

import gymnasium as gym
import numpy as np
import pytest
import torch

import saei
from agents.config import DQNConfig, PSADPGConfig, make_config
from agents.dqn import DQN
from agents.psadpg import PSADPG
from agents.replay import Batch

ACROBOT = gym.make("Acrobot-v1")


def _batch(obs, action, reward, next_obs, terminated, discount):
    t = torch.as_tensor
    return Batch(
        t(obs, dtype=torch.float32),
        t(action),
        t(reward, dtype=torch.float32),
        t(next_obs, dtype=torch.float32),
        t(terminated, dtype=torch.float32),
        t(discount, dtype=torch.float32),
    )


def test_psadpg_acts_through_the_surrogate_env_and_stores_the_sampled_one_hot():
    agent = PSADPG(PSADPGConfig(), ACROBOT.observation_space, 3)
    env = agent.wrap_env(gym.make("Acrobot-v1"))
    assert isinstance(env, saei.SurrogateProbabilityEnv)
    obs, _ = env.reset(seed=0)
    seen = set()
    for _ in range(60):
        p = agent.act(obs, eps=1.0)
        assert env.action_space.contains(p)
        obs, _, _, _, info = env.step(p)
        stored = agent.stored_action(p, info)
        assert stored.dtype == np.float32 and stored.sum() == 1.0
        assert int(stored.argmax()) == int(info["task_action"])
        seen.add(int(info["task_action"]))
    assert seen == {0, 1, 2}


def test_psadpg_store_probs_keeps_the_sampled_distribution():
    agent = PSADPG(PSADPGConfig(store="probs"), ACROBOT.observation_space, 3)
    info = {"task_action": 1, "action_probs": np.array([0.2, 0.5, 0.3])}
    np.testing.assert_allclose(agent.stored_action(None, info), [0.2, 0.5, 0.3])


def test_psadpg_one_hot_honours_the_action_space_start():
    agent = PSADPG(PSADPGConfig(), ACROBOT.observation_space, 3, action_start=-1)
    assert agent.stored_action(None, {"task_action": -1}).tolist() == [1.0, 0.0, 0.0]


def test_psadpg_epsilon_mixing_of_the_actor_output():
    agent = PSADPG(PSADPGConfig(), ACROBOT.observation_space, 3)
    obs = np.ones(6, np.float32)
    p = agent.probs(obs)
    for eps in (0.0, 0.02, 0.5, 1.0):
        np.testing.assert_allclose(agent.act(obs, eps), (1 - eps) * p + eps / 3, rtol=1e-6)


@pytest.mark.parametrize("critic", ["expected", "concat"])
def test_psadpg_critic_target_bootstraps_through_truncation_only(critic):
    cfg = PSADPGConfig(critic=critic, lr=1e-12)
    agent = PSADPG(cfg, ACROBOT.observation_space, 3)
    obs = np.random.default_rng(0).normal(size=(2, 6))
    nxt = np.random.default_rng(1).normal(size=(2, 6))
    with torch.no_grad():
        nxt_t = torch.as_tensor(nxt, dtype=torch.float32)
        v_next = agent.critic_target(nxt_t, agent.actor_target(nxt_t))
        onehot = torch.eye(3)[[0, 1]]
        q = agent.critic(torch.as_tensor(obs, dtype=torch.float32), onehot)
    # row 0 truncated (terminated = 0): bootstraps; row 1 terminated: does not
    b = _batch(obs, onehot, [1.0, 1.0], nxt, [0.0, 1.0], [0.9, 0.9])
    loss, actor_loss = agent.update(b)
    target = torch.tensor([1.0 + 0.9 * float(v_next[0]), 1.0])
    assert loss == pytest.approx(float(((q - target) ** 2).mean()), rel=1e-4)
    assert actor_loss is not None


def test_psadpg_actor_step_moves_p_towards_the_better_action():
    torch.manual_seed(0)
    agent = PSADPG(PSADPGConfig(lr=1e-2), ACROBOT.observation_space, 3)
    obs = np.zeros((32, 6), np.float32)
    # all transitions: action 2 gets reward 1, the others 0; terminal, so Q = reward
    actions = np.eye(3, dtype=np.float32)[np.arange(32) % 3]
    rewards = (np.arange(32) % 3 == 2).astype(np.float32)
    b = _batch(obs, actions, rewards, obs, np.ones(32), np.ones(32))
    for _ in range(300):
        agent.update(b)
    assert agent.probs(obs[0]).argmax() == 2


def test_dqn_epsilon_greedy_and_stored_index():
    agent = DQN(DQNConfig(seed=0), ACROBOT.observation_space, 3, action_start=1)
    obs = np.zeros(6, np.float32)
    greedy = agent.act(obs, 0.0)
    assert greedy == int(agent.q_values(obs).argmax()) + 1
    acts = {agent.act(obs, 1.0) for _ in range(100)}
    assert acts == {1, 2, 3}
    assert agent.stored_action(3, {}) == 2


@pytest.mark.parametrize("double", [False, True])
def test_dqn_target_and_double(double):
    agent = DQN(DQNConfig(double=double, loss="mse", lr=1e-12), ACROBOT.observation_space, 3)
    obs = np.random.default_rng(0).normal(size=(2, 6))
    nxt = np.random.default_rng(1).normal(size=(2, 6))
    with torch.no_grad():
        nxt_t = torch.as_tensor(nxt, dtype=torch.float32)
        q_targ = agent.q_target(nxt_t)
        if double:
            v = q_targ.gather(1, agent.q(nxt_t).argmax(1, keepdim=True)).squeeze(1)
        else:
            v = q_targ.max(1).values
        q = agent.q(torch.as_tensor(obs, dtype=torch.float32))[[0, 1], [2, 0]]
    b = _batch(obs, np.array([2, 0]), [0.5, 0.5], nxt, [0.0, 1.0], [0.99, 0.99])
    loss, actor_loss = agent.update(b)
    target = torch.tensor([0.5 + 0.99 * float(v[0]), 0.5])
    assert loss == pytest.approx(float(((q - target) ** 2).mean()), rel=1e-4)
    assert actor_loss is None


def test_agents_state_dict_roundtrip():
    a = DQN(DQNConfig(seed=1, dueling=True), ACROBOT.observation_space, 3)
    b = DQN(DQNConfig(seed=2, dueling=True), ACROBOT.observation_space, 3)
    b.load_state_dict(a.state_dict())
    obs = np.ones(6, np.float32)
    np.testing.assert_array_equal(a.q_values(obs), b.q_values(obs))
    assert a.act(obs, 0.5) == b.act(obs, 0.5)


def test_task_policies():
    agent = PSADPG(PSADPGConfig(), ACROBOT.observation_space, 3)
    obs = np.ones(6, np.float32)
    assert agent.task_policy("greedy")(obs) == int(agent.probs(obs).argmax())
    draws = {agent.task_policy("sample", seed=0)(obs) for _ in range(5)}
    assert draws <= {0, 1, 2}
    dqn = DQN(DQNConfig(), ACROBOT.observation_space, 3)
    assert dqn.task_policy("greedy")(obs) == int(dqn.q_values(obs).argmax())
    assert dqn.task_policy("sample", seed=0)(obs) in (0, 1, 2)


def test_config_validation_messages():
    with pytest.raises(ValueError, match="gamma must be in"):
        make_config("dqn", gamma=1.5)
    with pytest.raises(ValueError, match="store must be one of"):
        make_config("psadpg", store="logits")
    with pytest.raises(TypeError, match="unknown dqn settings: critic"):
        make_config("dqn", critic="expected")
    with pytest.raises(ValueError, match="unknown algorithm 'ppo'"):
        make_config("ppo")
    with pytest.raises(ValueError, match="buffer_size \\(8\\) must be >= batch_size"):
        make_config("dqn", buffer_size=8)
