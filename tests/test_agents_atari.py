"""Atari: preprocessing, the frame buffer on real frames, a short smoke training."""

import json
import signal

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("ale_py")

from agents import train as train_cli  # noqa: E402
from agents.config import atari_overrides, make_config  # noqa: E402
from agents.envs import is_atari, make_task_env  # noqa: E402
from agents.loop import Interrupted, Trainer  # noqa: E402
from agents.replay import FrameReplayBuffer, sample  # noqa: E402
from agents.train import resolve_config  # noqa: E402


@pytest.mark.parametrize("env_id", ["ALE/Amidar-v5", "Amidar-v0"])
def test_atari_env_ids_are_preprocessed(env_id):
    assert is_atari(env_id)
    env = make_task_env(env_id)
    assert env.observation_space == gym.spaces.Box(0, 255, (4, 84, 84), np.uint8)
    assert env.action_space == gym.spaces.Discrete(10)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (4, 84, 84) and obs.dtype == np.uint8
    assert all(np.array_equal(obs[0], obs[k]) for k in range(4))  # reset stack repeats frame
    obs2, reward, *_ = env.step(1)
    assert np.array_equal(obs2[:3], obs[1:])
    env.close()


def test_frame_buffer_returns_the_env_stacks_on_real_frames():
    env = make_task_env("ALE/Amidar-v5", max_num_frames_per_episode=160)  # 40-step episodes
    buf = FrameReplayBuffer(100, (), gamma=0.99, action_dtype=np.int64, seed=0)
    rng = np.random.default_rng(0)
    stored = []
    obs, _ = env.reset(seed=0)
    for _ in range(130):  # > capacity, crossing episode ends (truncations)
        nxt, _, term, trunc, _ = env.step(int(rng.integers(10)))
        buf.add(obs, len(stored), 0.0, nxt, term, trunc)
        stored.append((obs, nxt))
        obs = nxt
        if term or trunc:
            obs, _ = env.reset()
    b = sample(buf, 64)
    for i in range(64):
        o, n = stored[int(b.action[i])]
        np.testing.assert_array_equal(b.obs[i].numpy(), o)
        np.testing.assert_array_equal(b.next_obs[i].numpy(), n)
    assert buf.nbytes / buf.capacity <= 7.5 * 1000


def test_atari_defaults_apply_unless_a_flag_sets_them():
    cfg = resolve_config("dqn", {"env_id": "ALE/Amidar-v5", "lr": 3e-4})
    assert cfg.hidden == 512 and cfg.clip_rewards and cfg.lr == 3e-4
    assert cfg.gamma == atari_overrides()["gamma"]
    assert resolve_config("dqn", {}).hidden == 64


def test_n_step_on_atari_is_one_line_and_builds_nothing(tmp_path, capsys):
    out = tmp_path / "runs"
    argv = ["dqn", "--env", "ALE/Pong-v5", "--n-step", "3", "--out", str(out)]
    assert train_cli.main(argv) == 2 and not out.exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == "saei-train: error: n_step must be 1 with the Atari frame buffer, got 3"


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["psadpg", "dqn"])
def test_atari_smoke_training(tmp_path, algo):
    overrides = {**atari_overrides(), "env_id": "ALE/Amidar-v5", "total_steps": 300}
    overrides.update(buffer_size=1000, learning_starts=100, checkpoint_every=0, hidden=64)
    cfg = make_config(algo, **overrides)
    trainer = Trainer(algo, cfg, tmp_path, progress=False)
    update, calls = trainer.update, {"n": 0}

    def interrupting_update(batch):
        calls["n"] += 1
        if calls["n"] == 20:
            signal.raise_signal(signal.SIGINT)
        return update(batch)

    trainer.update = interrupting_update
    with pytest.raises(Interrupted):
        trainer.run()
    # ALE state cannot be pickled: the resumed run drops the unfinished episode
    (summary,) = Trainer(algo, None, tmp_path, resume=True, progress=False).run()
    assert summary["total_steps"] == 300 and summary["updates"] == 51
    assert json.loads((tmp_path / "summary.json").read_text())["config"]["clip_rewards"]
