"""The training loop shared by PSADPG and DQN, with checkpoints and resume.

A run directory holds ``metrics.csv`` (one row per finished episode),
``summary.json`` and ``checkpoint.pt``. Checkpoints are written atomically
(temporary file, then ``os.replace``) every ``checkpoint_every`` steps, at the
end, and on SIGINT/SIGTERM. A checkpoint holds everything the loop needs to
continue bit-for-bit: networks, optimisers, replay contents, every RNG, the
env itself (pickled; Atari envs cannot be, see below), the current episode,
and the byte length of ``metrics.csv`` when it was written. ``resume``
truncates ``metrics.csv`` back to that length, so rows written after the last
checkpoint are recomputed, never duplicated, and none are lost.

Atari (ALE) envs do not survive pickling with their emulator state, so a
resumed Atari run starts a fresh episode: the unfinished episode is dropped
(no row is written for it) and training continues to the same total steps.
"""

from __future__ import annotations

import csv
import io
import json
import os
import pickle
import platform
import signal
import sys
import time
from collections import deque
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch

from agents.base import Agent
from agents.config import CONFIGS, CommonConfig
from agents.envs import is_atari, make_task_env
from agents.replay import FrameReplayBuffer, NStepWriter, ReplayBuffer
from agents.schedules import LinearSchedule

CHECKPOINT_FORMAT = "saei-agents-checkpoint-v1"
METRICS_FIELDS = (
    "step",
    "episode",
    "return",
    "length",
    "mean_return_100",
    "epsilon",
    "loss",
    "actor_loss",
)


class CheckpointError(ValueError):
    """A checkpoint is missing, unreadable, or belongs to another algorithm."""


class RunExistsError(ValueError):
    """The output directory already holds a run and ``resume`` was not asked for."""


class Interrupted(Exception):
    """Training stopped on a signal after saving a checkpoint."""

    def __init__(self, signum: int, step: int, path: Path) -> None:
        super().__init__(
            f"interrupted by signal {signum} at step {step}; checkpoint saved to {path}"
        )
        self.signum = signum
        self.step = step


def make_agent(algo: str, cfg: CommonConfig, env: Any) -> Agent:
    """Build the agent for ``algo`` on the task env ``env``'s spaces.

    Example:
        >>> from agents.config import make_config
        >>> from agents.envs import make_task_env
        >>> make_agent("dqn", make_config("dqn"), make_task_env("Acrobot-v1")).algo
        'dqn'
    """
    from agents.dqn import DQN
    from agents.psadpg import PSADPG

    classes: dict[str, type[Agent]] = {"psadpg": PSADPG, "dqn": DQN}
    space = env.action_space
    return classes[algo](cfg, env.observation_space, int(space.n), int(space.start))  # type: ignore[arg-type]


def make_replay(agent: Agent, cfg: CommonConfig) -> tuple[Any, Any]:
    """The replay buffer for ``agent`` and the writer the loop adds to.

    Frame stacks get a :class:`FrameReplayBuffer`, anything else a
    :class:`ReplayBuffer` behind an :class:`NStepWriter`.

    Example:
        >>> from agents.config import make_config
        >>> from agents.envs import make_task_env
        >>> cfg = make_config("dqn", n_step=3)
        >>> buffer, writer = make_replay(make_agent("dqn", cfg, make_task_env("CartPole-v1")), cfg)
        >>> type(buffer).__name__, writer.n
        ('ReplayBuffer', 3)
    """
    if agent.image:
        if cfg.n_step != 1:
            raise ValueError("n_step > 1 is not supported with the Atari frame buffer")
        stack = int(agent.obs_space.shape[0])  # type: ignore[index]
        buffer: Any = FrameReplayBuffer(
            cfg.buffer_size,
            agent.action_shape,
            gamma=cfg.gamma,
            stack=stack,
            action_dtype=agent.action_dtype,
            seed=cfg.seed,
        )
        return buffer, buffer
    shape = agent.obs_space.shape
    assert shape is not None
    buffer = ReplayBuffer(
        cfg.buffer_size,
        tuple(shape),
        agent.action_shape,
        gamma=cfg.gamma,
        obs_dtype=np.float32,
        action_dtype=agent.action_dtype,
        seed=cfg.seed,
    )
    return buffer, NStepWriter(buffer, cfg.n_step, cfg.gamma)


def versions() -> dict[str, str]:
    """Versions of the packages a result depends on.

    Example:
        >>> {"python", "torch", "numpy", "gymnasium"} <= set(versions())
        True
    """
    out = {"python": platform.python_version(), "torch": torch.__version__, "numpy": np.__version__}
    for name in ("gymnasium", "saei", "ale_py"):
        try:
            mod = __import__(name)
            out[name] = str(getattr(mod, "__version__", "unknown"))
        except ImportError:
            pass
    return out


def load_checkpoint(path: Path, algo: str | None = None) -> dict[str, Any]:
    """Read and check a checkpoint; ``algo`` (if given) must match the saved one.

    Raises:
        CheckpointError: missing, unreadable, not ours, or from another algorithm.

    Example:
        >>> load_checkpoint(Path("no/such/dir/checkpoint.pt"))
        Traceback (most recent call last):
        ...
        agents.loop.CheckpointError: no checkpoint at no/such/dir/checkpoint.pt
    """
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}")
    try:
        # Our own checkpoints hold NumPy arrays and a pickled env: trusted files only.
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # noqa: BLE001 - any failure to read means a bad file
        raise CheckpointError(
            f"cannot read checkpoint {path}: {type(exc).__name__}: {exc}"
        ) from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path} is not a saei-agents checkpoint")
    if algo is not None and ckpt["algo"] != algo:
        raise CheckpointError(
            f"checkpoint {path} was written by {ckpt['algo']}, not {algo}; "
            f"resume it with 'saei-train {ckpt['algo']} --resume --out {path.parent}'"
        )
    return ckpt


def config_from_checkpoint(ckpt: dict[str, Any]) -> CommonConfig:
    """The config a checkpoint was trained with.

    Example:
        >>> config_from_checkpoint({"algo": "dqn", "config": {"lr": 0.01}}).lr
        0.01
    """
    return CONFIGS[ckpt["algo"]](**ckpt["config"])


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _fmt(x: float | None) -> str:
    return "" if x is None else repr(float(x))


class Trainer:
    """One training run of ``algo`` in ``out_dir`` (fresh or resumed).

    Args:
        algo: ``psadpg`` or ``dqn``.
        cfg: its config (ignored on resume: the checkpoint's config is used).
        out_dir: run directory.
        resume: continue from ``out_dir/checkpoint.pt``.
        progress: show a tqdm progress bar.

    Example:
        >>> import tempfile
        >>> from agents.config import make_config
        >>> cfg = make_config("dqn", total_steps=300, learning_starts=100, checkpoint_every=0)
        >>> with tempfile.TemporaryDirectory() as d:
        ...     summary = Trainer("dqn", cfg, Path(d) / "run", progress=False).run()
        >>> summary["total_steps"], summary["complete"]
        (300, True)
    """

    def __init__(
        self,
        algo: str,
        cfg: CommonConfig | None,
        out_dir: str | Path,
        resume: bool = False,
        progress: bool = True,
    ) -> None:
        self.algo = algo
        self.out = Path(out_dir)
        self.ckpt_path = self.out / "checkpoint.pt"
        self.metrics_path = self.out / "metrics.csv"
        self.summary_path = self.out / "summary.json"
        self.progress = progress
        self.ckpt: dict[str, Any] | None = None
        if resume:
            self.ckpt = load_checkpoint(self.ckpt_path, algo)
            cfg = config_from_checkpoint(self.ckpt)
            if not self.metrics_path.is_file():
                raise CheckpointError(f"{self.metrics_path} is missing; cannot resume")
            if self.metrics_path.stat().st_size < self.ckpt["loop"]["metrics_bytes"]:
                raise CheckpointError(f"{self.metrics_path} is shorter than the checkpoint records")
        else:
            if cfg is None:
                raise ValueError("a config is needed for a fresh run")
            existing = [p.name for p in (self.ckpt_path, self.metrics_path) if p.exists()]
            if existing:
                raise RunExistsError(
                    f"{self.out} already holds a run ({', '.join(existing)}); "
                    "pass --resume to continue it or choose another --out"
                )
        assert cfg is not None
        cfg.validate()
        self.cfg = cfg
        self.atari = is_atari(cfg.env_id)
        task_env = make_task_env(cfg.env_id)
        self.agent = make_agent(algo, cfg, task_env)
        self.env = self.agent.wrap_env(task_env)
        self.buffer, self.writer = make_replay(self.agent, cfg)
        self._stop: int | None = None

    # --- checkpoints ---------------------------------------------------------
    def _save(self, loop: dict[str, Any], obs: np.ndarray, metrics_file: io.TextIOBase) -> None:
        metrics_file.flush()
        os.fsync(metrics_file.fileno())
        env_state = None
        if not self.atari:
            try:
                env_state = pickle.dumps(self.env)
            except Exception:  # noqa: BLE001 - unpicklable env: resume starts a new episode
                env_state = None
        ckpt = {
            "format": CHECKPOINT_FORMAT,
            "algo": self.algo,
            "config": asdict(self.cfg),
            "versions": versions(),
            "agent": self.agent.state_dict(),
            "buffer": self.buffer.state_dict(),
            "writer": self.writer.state_dict() if self.writer is not self.buffer else None,
            "env": env_state,
            "obs": np.array(obs, copy=True),
            "loop": {**loop, "metrics_bytes": metrics_file.tell()},
        }
        buf = io.BytesIO()
        torch.save(ckpt, buf)
        _atomic_write_bytes(self.ckpt_path, buf.getvalue())

    def _on_signal(self, signum: int, frame: Any) -> None:
        self._stop = signum

    # --- the loop ------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        """Train to ``total_steps``; returns the summary (also written to summary.json).

        Raises:
            Interrupted: after SIGINT/SIGTERM, once the checkpoint is saved.
        """
        cfg, agent, env = self.cfg, self.agent, self.env
        torch.set_num_threads(cfg.torch_threads)
        self.out.mkdir(parents=True, exist_ok=True)

        if self.ckpt is None:
            loop: dict[str, Any] = {
                "step": 0,
                "episode": 0,
                "ep_return": 0.0,
                "ep_length": 0,
                "recent": [],
                "loss_sum": 0.0,
                "loss_n": 0,
                "actor_loss_sum": 0.0,
                "actor_loss_n": 0,
                "wall_time": 0.0,
                "updates": 0,
            }
            obs, _ = env.reset(seed=cfg.seed)
            metrics_file = open(self.metrics_path, "w", newline="")  # noqa: SIM115
            csv.writer(metrics_file).writerow(METRICS_FIELDS)
            metrics_file.flush()
        else:
            ck = self.ckpt
            loop = dict(ck["loop"])
            try:
                agent.load_state_dict(ck["agent"])
                self.buffer.load_state_dict(ck["buffer"])
                if ck["writer"] is not None:
                    self.writer.load_state_dict(ck["writer"])
            except (KeyError, RuntimeError, ValueError) as exc:
                raise CheckpointError(
                    f"checkpoint {self.ckpt_path} does not fit its own config: {exc!r}"
                ) from None
            metrics_file = open(self.metrics_path, "r+", newline="")  # noqa: SIM115
            metrics_file.truncate(loop["metrics_bytes"])
            metrics_file.seek(loop["metrics_bytes"])
            if ck["env"] is not None:
                env.close()
                env = self.env = pickle.loads(ck["env"])
                obs = ck["obs"]
            else:
                # The env's state was not saved (Atari): drop the unfinished episode.
                if isinstance(self.buffer, FrameReplayBuffer):
                    self.buffer.abandon_episode()
                elif isinstance(self.writer, NStepWriter):
                    self.writer.pending.clear()
                loop.update(ep_return=0.0, ep_length=0)
                obs, _ = env.reset(seed=cfg.seed + 1_000_003 * (loop["step"] + 1))
        writer = csv.writer(metrics_file)

        step = int(loop["step"])
        total = cfg.total_steps
        recent: deque[float] = deque(loop["recent"], maxlen=100)
        episode = int(loop["episode"])
        ep_return = float(loop["ep_return"])
        ep_length = int(loop["ep_length"])
        loss_sum, loss_n = float(loop["loss_sum"]), int(loop["loss_n"])
        aloss_sum, aloss_n = float(loop["actor_loss_sum"]), int(loop["actor_loss_n"])
        updates = int(loop["updates"])
        eps = LinearSchedule(cfg.eps_start, cfg.eps_end, cfg.eps_steps)
        clip = cfg.clip_rewards
        learning_starts, train_freq = cfg.learning_starts, cfg.train_freq
        target_update, ckpt_every = cfg.target_update, cfg.checkpoint_every
        batch_size = cfg.batch_size
        act, stored, update = agent.act, agent.stored_action, agent.update
        add, sample = self.writer.add, self.buffer.sample
        env_step = env.step

        def snapshot() -> dict[str, Any]:
            return {
                "step": step,
                "episode": episode,
                "ep_return": ep_return,
                "ep_length": ep_length,
                "recent": list(recent),
                "loss_sum": loss_sum,
                "loss_n": loss_n,
                "actor_loss_sum": aloss_sum,
                "actor_loss_n": aloss_n,
                "wall_time": loop["wall_time"] + (time.perf_counter() - t0),
                "updates": updates,
            }

        old_handlers = {
            s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)
        }
        pbar = None
        if self.progress:
            from tqdm import tqdm

            pbar = tqdm(
                total=total,
                initial=step,
                unit="step",
                dynamic_ncols=True,
                mininterval=1.0,
                desc=f"{self.algo} {cfg.env_id}",
                file=sys.stderr,
            )
        t0 = time.perf_counter()
        last_postfix = 0.0
        e = eps(step)
        try:
            while step < total:
                e = eps(step)
                action = act(obs, e)
                next_obs, reward, terminated, truncated, info = env_step(action)
                r = float(reward)
                add(
                    obs,
                    stored(action, info),
                    (r > 0) - (r < 0) if clip else r,
                    next_obs,
                    terminated,
                    truncated,
                )
                ep_return += r
                ep_length += 1
                step += 1
                if terminated or truncated:
                    episode += 1
                    recent.append(ep_return)
                    mean100 = sum(recent) / len(recent)
                    writer.writerow(
                        (
                            step,
                            episode,
                            repr(ep_return),
                            ep_length,
                            repr(mean100),
                            repr(e),
                            _fmt(loss_sum / loss_n if loss_n else None),
                            _fmt(aloss_sum / aloss_n if aloss_n else None),
                        )
                    )
                    metrics_file.flush()  # rows are visible as they come (fsync at checkpoints)
                    ep_return, ep_length = 0.0, 0
                    loss_sum = aloss_sum = 0.0
                    loss_n = aloss_n = 0
                    obs, _ = env.reset()
                    if pbar is not None and time.perf_counter() - last_postfix > 1.0:
                        last_postfix = time.perf_counter()
                        pbar.set_postfix(mean100=f"{mean100:.1f}", eps=f"{e:.3f}", refresh=False)
                else:
                    obs = next_obs
                if step >= learning_starts and step % train_freq == 0:
                    loss, aloss = update(sample(batch_size))
                    updates += 1
                    loss_sum += loss
                    loss_n += 1
                    if aloss is not None:
                        aloss_sum += aloss
                        aloss_n += 1
                if step % target_update == 0:
                    agent.sync_target()
                if pbar is not None:
                    pbar.update(1)
                if ckpt_every and step % ckpt_every == 0 and step < total:
                    self._save(snapshot(), obs, metrics_file)
                if self._stop is not None:
                    self._save(snapshot(), obs, metrics_file)
                    raise Interrupted(self._stop, step, self.ckpt_path)
            state = snapshot()
            self._save(state, obs, metrics_file)
        finally:
            for s, h in old_handlers.items():
                signal.signal(s, h)
            if pbar is not None:
                pbar.close()
            metrics_file.close()
        summary = {
            "algo": self.algo,
            "env_id": cfg.env_id,
            "seed": cfg.seed,
            "total_steps": step,
            "episodes": episode,
            "final_mean_return_100": (sum(recent) / len(recent)) if recent else None,
            # over all segments of a resumed run (training time only, setup excluded)
            "env_steps_per_s": step / state["wall_time"] if state["wall_time"] > 0 else None,
            "wall_time_s": state["wall_time"],
            "updates": updates,
            "complete": step >= total,
            "config": asdict(cfg),
            "versions": versions(),
        }
        self.summary_path.write_text(json.dumps(summary, indent=2) + "\n")
        return summary


__all__ = [
    "CHECKPOINT_FORMAT",
    "CheckpointError",
    "Interrupted",
    "METRICS_FIELDS",
    "RunExistsError",
    "Trainer",
    "config_from_checkpoint",
    "load_checkpoint",
    "make_agent",
    "make_replay",
]
