"""SB3 policies made for the simplex: actors on the simplex, critics exact for the surrogate."""

from __future__ import annotations

import math
import re

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces

import saei
from saei.simplex import normalize

sb3 = pytest.importorskip("saei.integrations.sb3_simplex")
from stable_baselines3 import DDPG, SAC, TD3  # noqa: E402
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor  # noqa: E402

from saei.integrations.sb3 import OneHotReplayBuffer  # noqa: E402
from saei.integrations.sb3_presets import continuous_preset  # noqa: E402

SimplexBlocks = sb3.SimplexBlocks
SimplexCritic = sb3.SimplexCritic
SimplexEntropyTarget = sb3.SimplexEntropyTarget
SimplexFloorNoise = sb3.SimplexFloorNoise
SimplexSACPolicy = sb3.SimplexSACPolicy
SimplexTD3Policy = sb3.SimplexTD3Policy

COMPOSITE = spaces.Tuple(
    [spaces.Discrete(3), spaces.MultiBinary(2), spaces.Box(-2.0, 2.0, (2,), np.float32)]
)


class OneState(gym.Env[np.ndarray, np.ndarray]):
    """A two-feature observation and a given surrogate action space; reward 0."""

    observation_space = spaces.Box(-1.0, 1.0, (2,), np.float32)

    def __init__(self, action_space: spaces.Space) -> None:
        self.action_space = action_space

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(2, np.float32), {}

    def step(self, action):
        return np.zeros(2, np.float32), 0.0, False, False, {}


def policy_for(task_space: spaces.Space, cls=SimplexTD3Policy, **kwargs):
    surrogate = saei.SurrogateProbabilityEnv(OneState(task_space)).action_space
    model = (TD3 if cls is SimplexTD3Policy else SAC)(
        cls,
        OneState(surrogate),
        policy_kwargs={"task_action_space": task_space, "net_arch": [16], **kwargs},
        seed=0,
        device="cpu",
    )
    return model.policy


@pytest.mark.parametrize(
    "task_space", [spaces.Discrete(4), spaces.MultiDiscrete([2, 3]), COMPOSITE]
)
def test_the_actor_acts_on_the_simplex_inside_the_envs_box(task_space):
    policy = policy_for(task_space)
    blocks = SimplexBlocks.from_space(task_space)
    obs = th.randn(64, 2) * 5
    with th.no_grad():
        p = policy.unscale_action(policy.actor(obs).numpy())  # what the env receives
    assert np.all(p >= policy.action_space.low - 1e-6)
    assert np.all(p <= policy.action_space.high + 1e-6)
    for block in blocks.simplex:
        np.testing.assert_allclose(p[:, block].sum(axis=1), 1.0, atol=1e-5)


def _random_scaled(blocks: SimplexBlocks, rng: np.random.Generator, n: int) -> th.Tensor:
    x = rng.uniform(0.0, 1.0, (n, blocks.size))
    for block in blocks.simplex:
        x[:, block] = rng.dirichlet(np.ones(block.stop - block.start), n)
    return th.as_tensor(2.0 * x - 1.0, dtype=th.float32)


@pytest.mark.parametrize(
    "task_space", [spaces.Discrete(4), spaces.MultiDiscrete([2, 3]), COMPOSITE]
)
def test_the_critic_is_linear_along_segments_of_each_simplex_block(task_space):
    policy = policy_for(task_space)
    blocks = SimplexBlocks.from_space(task_space)
    rng = np.random.default_rng(0)
    obs = th.randn(32, 2)
    a, b = _random_scaled(blocks, rng, 32), _random_scaled(blocks, rng, 32)
    for block in blocks.simplex:  # move one block from a's to b's, the others held at a's
        end = a.clone()
        end[:, block] = b[:, block]
        for lam in (0.25, 0.5, 0.9):
            mid = a.clone()
            mid[:, block] = lam * a[:, block] + (1 - lam) * end[:, block]
            with th.no_grad():
                q_a, q_end, q_mid = (policy.critic(obs, x) for x in (a, end, mid))
            for qa, qe, qm in zip(q_a, q_end, q_mid, strict=True):
                th.testing.assert_close(qm, lam * qa + (1 - lam) * qe, atol=1e-5, rtol=1e-5)


def test_at_a_one_hot_action_the_critic_reads_that_actions_entry_of_its_table():
    policy = policy_for(spaces.Discrete(3))
    critic = policy.critic
    obs = th.randn(5, 2)
    with th.no_grad():
        table = critic.q_networks[0](critic.extract_features(obs, critic.features_extractor))
        for action in range(3):
            onehot = -th.ones(5, 3)
            onehot[:, action] = 1.0  # SB3's scaled one-hot, as OneHotReplayBuffer stores it
            th.testing.assert_close(critic(obs, onehot)[0][:, 0], table[:, action])


def test_the_critic_normalises_the_action_as_the_env_does():
    blocks = SimplexBlocks.from_space(spaces.Discrete(4))
    rng = np.random.default_rng(1)
    x = rng.uniform(-0.5, 1.0, (200, 4))
    x[:3] = [[0.0, 0.0, 0.0, 0.0], [-1.0, -0.2, -0.3, 0.0], [0.0, 0.0, 0.0, 1e-7]]
    got = blocks.factors(th.as_tensor(x))[0].numpy()
    np.testing.assert_allclose(got, normalize(x), atol=1e-12)


def test_sac_critic_reads_the_normalised_gaussian_action():
    policy = policy_for(spaces.Discrete(3), cls=SimplexSACPolicy)
    obs = th.randn(4, 2)
    scaled = th.tensor([[0.0, 0.0, -1.0]] * 4)  # [0.5, 0.5, 0] on [0, 1]: sums to 1 already
    doubled = th.tensor([[1.0, 1.0, -1.0]] * 4)  # [1, 1, 0]: the env normalises to the same
    with th.no_grad():
        th.testing.assert_close(policy.critic(obs, scaled), policy.critic(obs, doubled))


def test_entropy_bonus_enters_only_the_actors_objective():
    policy = policy_for(spaces.Discrete(2), ent_coef=0.5)
    critic = policy.critic
    obs = th.randn(3, 2)
    uniform = th.zeros(3, 2)  # scaled (0.5, 0.5)
    with th.no_grad():
        q = critic(obs, uniform)[0]
        th.testing.assert_close(critic.q1_forward(obs, uniform), q + 0.5 * np.log(2.0))


def _auto_td3(ratio: float, start: str = "auto_0.5", **kwargs):
    return TD3(
        SimplexTD3Policy,
        saei.SurrogateProbabilityEnv(OneState(spaces.Discrete(3))),
        learning_starts=10,
        policy_kwargs={"ent_coef": start, "target_entropy_ratio": ratio, "net_arch": [16]},
        seed=0,
        device="cpu",
        **kwargs,
    )


def test_a_learned_entropy_coefficient_falls_above_its_target_and_rises_below():
    # the fresh actor is near uniform: H near log 3, above 0.2 log 3 and below 1.0 log 3
    high, low = _auto_td3(0.2), _auto_td3(1.0)
    assert high.critic.target_entropy == pytest.approx(0.2 * np.log(3))
    for model in (high, low):
        assert model.critic.coefficient() == pytest.approx(0.5)
        model.learn(60, callback=SimplexEntropyTarget(learning_rate=0.01))
    # 50 Adam steps of about 0.01 each in log space, none before learning_starts
    assert high.critic.coefficient() == pytest.approx(0.5 * np.exp(-0.5), rel=0.05)
    assert low.critic.coefficient() == pytest.approx(0.5 * np.exp(0.5), rel=0.05)


def test_the_learned_coefficient_enters_the_actors_objective_and_is_saved(tmp_path):
    model = _auto_td3(0.2).learn(40, callback=SimplexEntropyTarget(learning_rate=0.01))
    alpha = model.critic.coefficient()
    obs, uniform = th.zeros(2, 2), th.zeros(2, 3)  # scaled (1/2, 1/2, 1/2): normalised uniform
    with th.no_grad():
        q = model.critic(obs, uniform)[0]
        bonus = model.critic.q1_forward(obs, uniform) - q
    th.testing.assert_close(bonus, th.full_like(q, alpha * np.log(3)))
    model.save(tmp_path / "model.zip")
    loaded = TD3.load(tmp_path / "model.zip", device="cpu")
    assert loaded.critic.coefficient() == pytest.approx(alpha) and alpha != pytest.approx(0.5)
    assert loaded.policy.target_entropy_ratio == 0.2


def test_the_entropy_target_needs_a_learned_coefficient():
    fixed = policy_for(spaces.Discrete(2), ent_coef=0.1)
    assert not fixed.critic.learned and fixed.critic.coefficient() == 0.1
    model = TD3(SimplexTD3Policy, saei.make("CartPole-v1"), learning_starts=10, device="cpu")
    with pytest.raises(
        TypeError,
        match=r"SimplexEntropyTarget learns SimplexTD3Policy's "
        r"ent_coef='auto' or 'auto_X'; this model's policy is SimplexTD3Policy",
    ):
        model.learn(20, callback=SimplexEntropyTarget())
    assert _auto_td3(0.5, start="auto").critic.coefficient() == pytest.approx(1.0)


class TinyTorso(BaseFeaturesExtractor):
    """A user's own features extractor (as MinAtar's conv torso would be)."""

    def __init__(self, observation_space: spaces.Box) -> None:
        super().__init__(observation_space, features_dim=8)
        self.net = th.nn.Sequential(th.nn.Linear(4, 8), th.nn.ReLU())

    def forward(self, obs: th.Tensor) -> th.Tensor:
        return self.net(obs)


@pytest.mark.parametrize(
    "algo, cls", [(TD3, SimplexTD3Policy), (DDPG, SimplexTD3Policy), (SAC, SimplexSACPolicy)]
)
def test_the_policies_train_with_one_hot_replay_and_a_custom_torso_and_reload(algo, cls, tmp_path):
    env = saei.make("CartPole-v1")
    model = algo(
        cls,
        env,
        replay_buffer_class=OneHotReplayBuffer,
        learning_starts=32,
        batch_size=16,
        policy_kwargs={"features_extractor_class": TinyTorso, "net_arch": [8]},
        seed=0,
        device="cpu",
    ).learn(80)
    stored = model.replay_buffer.actions[: model.replay_buffer.pos, 0]
    assert set(np.unique(stored)) <= {-1.0, 1.0}  # one-hot corners, not p
    model.save(tmp_path / "m.zip")
    loaded = algo.load(tmp_path / "m.zip", device="cpu")
    obs = env.reset(seed=3)[0]
    np.testing.assert_array_equal(
        model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0]
    )


def test_floor_noise_anneals_and_mixes_with_uniform_through_the_env():
    task = spaces.Discrete(3)
    env = saei.SurrogateProbabilityEnv(OneState(task))
    noise = SimplexFloorNoise(env.action_space, eps_start=0.3, eps_end=0.0, steps=2)
    p = np.array([0.2, 0.8, 0.0])
    scaled = np.clip(2 * p - 1 + noise(), -1, 1)  # what SB3 does with the noise
    env.reset(seed=0)
    probs = env.step(((scaled + 1) / 2).astype(np.float32))[4]["action_probs"]
    np.testing.assert_allclose(probs, 0.7 * p + 0.3 / 3, atol=1e-6)
    assert noise.eps == pytest.approx(0.15)
    noise()
    assert noise.eps == 0.0 and not noise().any()


def test_the_policies_are_handed_on_by_the_integrations_one_import():
    from saei.integrations import sb3 as integration

    names = ("SimplexTD3Policy", "SimplexSACPolicy", "SimplexCritic", "SimplexFloorNoise")
    for name in (*names, "SimplexEntropyTarget"):
        assert getattr(integration, name) is getattr(sb3, name)
        assert name in integration.__all__


def test_floor_noise_needs_no_joint_table():
    task = spaces.MultiDiscrete([10] * 4)  # 10000 joint actions: too many for SimplexCritic
    box = saei.SurrogateProbabilityEnv(OneState(task)).action_space
    noise = SimplexFloorNoise(box, 0.5, 0.5, task_action_space=task)
    assert noise().shape == (40,)


def test_bad_settings_are_refused_with_the_value():
    box = saei.make("CartPole-v1").action_space
    for bad in (-1, "auto_0", "auto_x", "automatic", math.inf, True):
        with pytest.raises(
            ValueError,
            match=rf"ent_coef must be a finite number >= 0, 'auto' or 'auto_X' with X > 0, "
            rf"received {re.escape(repr(bad))}$",
        ):
            policy_for(spaces.Discrete(2), ent_coef=bad)
    for bad in (0, 1.5):
        with pytest.raises(
            ValueError, match=rf"target_entropy_ratio must be in \(0, 1\], received {bad}"
        ):
            policy_for(spaces.Discrete(2), ent_coef="auto", target_entropy_ratio=bad)
    with pytest.raises(ValueError, match=r"learning_rate must be a number > 0, received 0"):
        SimplexEntropyTarget(learning_rate=0)
    with pytest.raises(TypeError, match=r"Box\(0, 1\) action space of saei.SurrogateProbab"):
        TD3(SimplexTD3Policy, saei.SurrogateLogitEnv(gym.make("CartPole-v1")), device="cpu")
    with pytest.raises(ValueError, match=r"has 3 surrogate entries, but the action space"):
        SimplexFloorNoise(box, task_action_space=spaces.Discrete(3))
    with pytest.raises(ValueError, match=r"eps_start must be in \[0, 1\], received 2"):
        SimplexFloorNoise(box, eps_start=2)
    with pytest.raises(ValueError, match=r"steps must be a positive int, received 0"):
        SimplexFloorNoise(box, steps=0)
    big = spaces.MultiDiscrete([20, 20, 20])
    with pytest.raises(ValueError, match=r"8000 joint discrete actions; SimplexCritic builds at"):
        policy_for(big)


@pytest.mark.slow
@pytest.mark.learning
def test_td3_with_the_simplex_policy_learns_cartpole_from_one_hot_replay_on_2_of_3_seeds():
    """TD3 + SimplexTD3Policy + OneHotReplayBuffer + SimplexFloorNoise on CartPole-v1.

    Settings: ``continuous_preset`` with 1000 warm-up steps, eps 1 -> 0.05 over
    5000 steps; scored (greedy, 10 episodes) every 2500 steps. Measured here
    (12500 steps traced per seed), greedy means at 2500/5000/7500/10000/12500:

    * own capability: seed 0 236, 243, 208, 198, 189; seed 1 347, 201, 391,
      300, 193; seed 2 229, 323, 309, 295, 351;
    * ``ATEN_CPU_CAPABILITY=default``: seed 0 237, 219, 234, 172, 156; seed 1
      346, 233, 232, 500, 144; seed 2 230, 316, 217, 186, 196.

    The test asks 2 of seeds 0, 1, 2 to reach 150 within 7500 steps: every
    seed was at 229 or more at 2500 steps (margin 79), and never below 201
    within 7500. SB3's own TD3 policy with the same buffer stays at 9.5 after
    50000 steps (docs/third_party.md).
    """
    from tests.learning import learn_until, seeds_that_learn

    th.set_num_threads(1)
    greedy = saei.make("CartPole-v1", sampling="greedy")

    def score(model) -> float:
        returns = []
        for k in range(10):
            obs, _ = greedy.reset(seed=10_000 + k)
            total, done = 0.0, False
            while not done:
                obs, reward, terminated, truncated, _ = greedy.step(model.predict(obs)[0])
                total, done = total + float(reward), terminated or truncated
            returns.append(total)
        return float(np.mean(returns))

    def learns(seed: int) -> bool:
        env = saei.make("CartPole-v1")
        noise = SimplexFloorNoise(env.action_space, 1.0, 0.05, 5000)
        settings = continuous_preset(
            seed=seed, learning_starts=1000, action_noise=noise,
            replay_buffer_class=OneHotReplayBuffer,
        )  # fmt: skip
        model = TD3(SimplexTD3Policy, env, **settings)
        scores = learn_until(model, 7500, 2500, score, target=150.0)
        print(f"seed {seed}: {scores}")
        return scores[-1][1] >= 150.0

    assert len(seeds_that_learn(learns, [0, 1, 2], k=2)) == 2
