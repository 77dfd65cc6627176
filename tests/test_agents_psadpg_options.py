"""PSADPG's options beyond the paper: the expected critic, twin critics, the entropy floor."""

import csv
import math

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents import train as train_cli
from agents.config import PSADPGConfig
from agents.networks import ExpectedCritic
from agents.psadpg import PSADPG, entropy
from agents.replay import Batch

SPACE = gym.make("Acrobot-v1").observation_space
MINATAR_FRAMES = gym.spaces.Box(0, 1, (4, 10, 10), bool)


def _batch(k, b, n, seed=0):
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(k, b, 6, generator=g)
    action = torch.eye(n)[torch.randint(0, n, (k, b), generator=g)]
    ones = torch.ones(k, b)
    return Batch(obs, action, torch.rand(k, b, generator=g), obs.flip(1), 0 * ones, 0.9 * ones)


@pytest.mark.parametrize("space", [SPACE, MINATAR_FRAMES], ids=["vector", "frames"])
def test_the_expected_critic_is_linear_in_p_on_vectors_and_frames(space):
    agent = PSADPG(PSADPGConfig(critic="expected"), [0, 1], space, 3)
    assert isinstance(agent.critic, ExpectedCritic)
    obs = torch.as_tensor(np.stack([space.sample() for _ in range(8)]), dtype=torch.float32)
    f = agent.critic.encoder(obs.view(2, 4, *space.shape))
    p, r = torch.softmax(torch.randn(2, 4, 3), -1), torch.softmax(torch.randn(2, 4, 3), -1)
    with torch.no_grad():
        q_mid = agent.critic(f, 0.3 * p + 0.7 * r)
        torch.testing.assert_close(q_mid, 0.3 * agent.critic(f, p) + 0.7 * agent.critic(f, r))
        table = agent.critic.q.from_features(f)
        torch.testing.assert_close(
            agent.critic(f, torch.eye(3)[[1] * 4].expand(2, 4, 3)), table[..., 1]
        )


@pytest.mark.parametrize(
    "critic, twin",
    [("concat", False), ("expected", False), ("expected", True), ("concat", True)],
    ids=["concat", "expected", "expected-twin", "concat-twin"],
)
def test_every_critic_keeps_learning_on_frames_through_its_shared_encoder(critic, twin):
    # The encoder is one module under two names; updates must keep training that one module.
    agent = PSADPG(PSADPGConfig(critic=critic, twin_critics=twin, lr=1e-3), [0], MINATAR_FRAMES, 3)
    g = torch.Generator().manual_seed(0)
    obs = (torch.rand(1, 8, *MINATAR_FRAMES.shape, generator=g) < 0.2).float()
    action = torch.eye(3)[torch.randint(0, 3, (1, 8), generator=g)]
    ones = torch.ones(1, 8)
    batch = Batch(obs, action, torch.rand(1, 8, generator=g), obs.flip(1), 0 * ones, 0.9 * ones)
    conv = agent.critic.encoder.conv.convs[0].weight
    before = conv.detach().clone()
    for _ in range(3):
        agent.update(batch)
    assert agent.critic.encoder.conv.convs[0].weight is conv  # still the optimiser's parameter
    assert not torch.equal(conv.detach(), before)


def test_twin_critics_train_both_heads_on_the_minimum_of_their_targets():
    agent = PSADPG(PSADPGConfig(critic="expected", twin_critics=True, lr=1e-12), [0], SPACE, 3)
    batch = _batch(1, 5, 3)
    with torch.no_grad():
        f_next = agent.critic_target.encoder(batch.next_obs)
        q_next = agent.critic_target(f_next, agent.actor_target(f_next))
        assert q_next.shape == (2, 1, 5) and not torch.equal(q_next[0], q_next[1])
        target = batch.reward + 0.9 * q_next.min(0).values
        q = agent.critic(agent.critic.encoder(batch.obs), batch.action)
    expected = ((q - target) ** 2).mean(-1).sum(0)  # both heads' losses, per seed
    losses = agent.update(batch)
    torch.testing.assert_close(losses["loss"], expected, rtol=1e-4, atol=1e-6)
    head_params = [set(map(id, h.parameters())) for h in agent.critic.heads]
    shared = head_params[0] & head_params[1]
    assert shared == set(map(id, agent.critic.encoder.parameters()))  # one encoder, two heads


def test_a_fixed_entropy_coefficient_enters_the_actor_loss_and_the_soft_target():
    alpha = 0.3
    agent = PSADPG(PSADPGConfig(critic="expected", ent_coef=str(alpha), lr=1e-12), [0], SPACE, 3)
    batch = _batch(1, 6, 3, seed=1)
    with torch.no_grad():
        f_next = agent.critic_target.encoder(batch.next_obs)
        p_next = agent.actor_target(f_next)
        soft = agent.critic_target(f_next, p_next) + alpha * entropy(p_next)
        target = batch.reward + 0.9 * soft
        f = agent.critic.encoder(batch.obs)
        q = agent.critic(f, batch.action)
        p = agent.actor(f)
        actor = -(agent.critic(f, p) + alpha * entropy(p)).mean(-1)
    losses = agent.update(batch)
    torch.testing.assert_close(losses["loss"], ((q - target) ** 2).mean(-1), rtol=1e-4, atol=1e-6)
    torch.testing.assert_close(losses["actor_loss"], actor, rtol=1e-4, atol=1e-6)


def test_auto_alpha_is_learned_per_seed_towards_the_target_entropy():
    cfg = PSADPGConfig(ent_coef="auto", target_entropy_ratio=0.5, lr=1e-2)
    agent = PSADPG(cfg, [0, 1], SPACE, 3)
    assert agent.target_entropy == pytest.approx(0.5 * math.log(3))
    agent.log_alpha.value.data[1] = -1.0  # the seeds' alphas are their own
    first = agent.update(_batch(2, 8, 3))["alpha"]
    assert first.shape == (2,)
    # the actor starts near uniform (entropy above the target): alpha falls
    assert first[0] < 1.0 and first[1] < math.exp(-1.0)
    for _ in range(20):
        last = agent.update(_batch(2, 8, 3))["alpha"]
    assert torch.all(last < first)
    state = agent.state_dict(1)
    assert state["modules"]["log_alpha"]["value"].shape == (1, 1)  # saved per seed


def test_the_defaults_are_the_papers_psadpg():
    cfg = PSADPGConfig()
    assert (cfg.critic, cfg.twin_critics, cfg.alpha()) == ("concat", False, 0.0)
    assert "log_alpha" not in PSADPG(cfg, [0], SPACE, 3).modules


def test_each_episode_row_reports_the_policys_entropy_and_how_greedy_it_is(tmp_path):
    out = tmp_path / "run"
    argv = ["psadpg", "--env", "CartPole-v1", "--total-steps", "300", "--learning-starts", "100"]
    assert train_cli.main([*argv, "--out", str(out), "--no-progress", "--eps-start", "0"]) == 0
    with open(out / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert rows and {"policy_entropy", "near_greedy_frac"} <= set(rows[0])
    for row in rows:
        assert 0.0 <= float(row["policy_entropy"]) <= math.log(2) + 1e-9
        assert 0.0 <= float(row["near_greedy_frac"]) <= 1.0
    assert float(rows[0]["policy_entropy"]) > 0.5  # an untrained softmax is near uniform


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--ent-coef", "-1"], "ent_coef must be 0, 'auto' or a finite number >= 0, got '-1'"),
        (["--ent-coef", "lots"], "ent_coef must be 0, 'auto' or a finite number >= 0, got 'lots'"),
        (["--ent-coef", "nan"], "ent_coef must be 0, 'auto' or a finite number >= 0, got 'nan'"),
        (["--target-entropy-ratio", "0"], "target_entropy_ratio must be in (0, 1], got 0.0"),
        (["--target-entropy-ratio", "1.5"], "target_entropy_ratio must be in (0, 1], got 1.5"),
    ],
)
def test_bad_entropy_settings_are_one_line_and_build_nothing(tmp_path, capsys, flags, message):
    out = tmp_path / "run"
    assert train_cli.main(["psadpg", "--out", str(out), *flags]) == 2
    err = capsys.readouterr().err
    assert err.strip() == f"saei-train: error: {message}"
    assert not out.exists()


def test_a_run_resumed_from_before_the_diagnostics_keeps_its_own_columns(tmp_path):
    from agents.metrics import METRICS_FIELDS, MetricsLog, read_curve

    path = tmp_path / "metrics.csv"
    old = MetricsLog(path)  # a run started before the diagnostics columns existed
    old.episode(10, 1, 1.0, 10, 1.0, 0.5, None, None)
    resumed = MetricsLog(path, old.sync(), None, ("policy_entropy", "near_greedy_frac"))
    assert resumed.extra_fields == ()
    resumed.episode(20, 2, 2.0, 10, 1.5, 0.4, 0.1, 0.2, [])
    assert read_curve(tmp_path).returns.tolist() == [1.0, 2.0]
    fresh = MetricsLog(tmp_path / "new.csv", None, None, ("policy_entropy",))
    fresh.episode(10, 1, 1.0, 10, 1.0, 0.5, None, None, [0.7])
    again = MetricsLog(tmp_path / "new.csv", fresh.sync(), None, ("policy_entropy",))
    assert again.extra_fields == ("policy_entropy",)
    assert (tmp_path / "new.csv").read_text().splitlines()[0].split(",") == [
        *METRICS_FIELDS,
        "policy_entropy",
    ]
