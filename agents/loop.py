"""The training loop shared by PSADPG and DQN: K seeds in lockstep, one process.

Each seed has its own env (one sub-env of a ``SyncVectorEnv``, see
:mod:`agents.envs`), replay buffer, exploration generator, networks and
optimiser state (see :mod:`agents.ensemble`); they share only the clock, so
every seed steps, updates and checkpoints at the same step counts. Seed s in
a batch starts exactly as seed s trained alone (same initial parameters, env
and sampling streams); the batched matmuls then agree with the single-seed
ones to floating-point noise.

Each seed writes an ordinary run directory (``metrics.csv``, ``summary.json``,
``checkpoint.pt``; see :mod:`agents.metrics` and :mod:`agents.checkpoint`).
Checkpoints are written every ``checkpoint_every`` steps, at the end and on
SIGINT/SIGTERM. ``resume`` truncates each ``metrics.csv`` back to what its
checkpoint recorded, so rows written after the last checkpoint are recomputed,
never duplicated, and none are lost. Classic-control runs resume bit for bit.
Atari (ALE) envs do not survive pickling with their emulator state, so a
resumed Atari run starts fresh episodes: the unfinished ones are dropped (no
row is written for them) and training continues to the same total steps.
"""

from __future__ import annotations

import dataclasses
import json
import pickle
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from agents.base import Agent
from agents.checkpoint import (
    CheckpointError,
    atomic_write_bytes,
    encode,
    load_checkpoint,
    unpickle_env,
    versions,
)
from agents.config import REGISTRY, CommonConfig, ConfigError
from agents.envs import is_atari, make_seed_envs, make_task_env, step_info, vectorize
from agents.metrics import MetricsLog
from agents.networks import is_image_space
from agents.replay import FrameReplayBuffer, NStepWriter, ReplayBuffer, SeedReplay
from agents.rundir import claim_run_dirs
from agents.schedules import LinearSchedule

DEVICES = ("auto", "cpu", "cuda")
#: What ``Trainer(compile=...)`` / ``saei-train --compile`` puts through ``torch.compile``.
COMPILE_MODES = ("none", "optimizer", "update")


class DeviceError(ValueError):
    """The requested device is not available here."""


class Interrupted(Exception):
    """Training stopped on a signal after saving the checkpoints."""

    def __init__(self, signum: int, step: int, paths: Sequence[Path]) -> None:
        where = ", ".join(str(p) for p in paths)
        super().__init__(
            f"interrupted by signal {signum} at step {step}; checkpoint saved to {where}"
        )
        self.signum = signum
        self.step = step


def resolve_device(name: str) -> torch.device:
    """``cpu``, ``cuda`` or ``auto`` (CUDA where available) as a torch device.

    Raises:
        DeviceError: ``cuda`` asked for on a machine without CUDA, or an unknown name.

    Example:
        >>> resolve_device("cpu")
        device(type='cpu')
    """
    if name not in DEVICES:
        raise DeviceError(f"device must be one of {DEVICES}, got {name!r}")
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise DeviceError(
            "--device cuda: CUDA is not available on this machine (torch sees no GPU)"
        )
    return torch.device(name)


def make_agent(
    algo: str,
    cfg: CommonConfig,
    seeds: Sequence[int],
    env: Any,
    device: torch.device | str = "cpu",
) -> Agent:
    """Build the agents of ``algo`` for ``seeds`` on the (single) task env ``env``'s spaces.

    Example:
        >>> from agents.config import make_config
        >>> make_agent("dqn", make_config("dqn"), [0, 1], make_task_env("Acrobot-v1")).k
        2
    """
    space = env.action_space
    return REGISTRY[algo].agent_class()(  # type: ignore[no-any-return]
        cfg,
        seeds,
        env.observation_space,
        int(space.n),
        int(space.start),
        device,
    )


def make_replay(agent: Agent, cfg: CommonConfig, device: torch.device | str = "cpu") -> SeedReplay:
    """One replay buffer per seed of ``agent``: frame buffers for frame stacks, else uniform.

    Example:
        >>> from agents.config import make_config
        >>> cfg = make_config("dqn", n_step=3)
        >>> replay = make_replay(make_agent("dqn", cfg, [0], make_task_env("CartPole-v1")), cfg)
        >>> type(replay.buffers[0]).__name__, replay.writers[0].n
        ('ReplayBuffer', 3)
    """
    shape = tuple(agent.obs_space.shape or ())
    action_shape = agent.stored_action_shape()
    action_dtype = np.int64 if agent.algo == "dqn" else np.float32
    frames = is_image_space(agent.obs_space) and agent.obs_space.dtype == np.uint8
    # Float observations are kept as float32; others keep their own dtype
    # (MinAtar's bool grids: 1 byte per cell; the encoder casts to float).
    space_dtype = np.dtype(agent.obs_space.dtype or np.float32)
    obs_dtype = np.dtype(np.float32) if space_dtype.kind == "f" else space_dtype
    action_bytes = int(np.prod(action_shape)) * np.dtype(action_dtype).itemsize
    per_transition = (
        int(np.prod(shape[1:])) + action_bytes + 10  # frame once, flags
        if frames
        else 2 * obs_dtype.itemsize * int(np.prod(shape)) + action_bytes + 12  # obs, next, 3 floats
    )
    check_memory(
        per_transition * cfg.buffer_size * agent.k,
        f"{agent.k} replay buffer(s) of {cfg.buffer_size} transitions",
    )
    buffers: list[Any] = []
    writers: list[Any] = []
    for seed in agent.seeds:
        if frames:
            if cfg.n_step != 1:
                raise ValueError("n_step > 1 is not supported with the Atari frame buffer")
            frame = FrameReplayBuffer(
                cfg.buffer_size, action_shape, cfg.gamma, shape[0], shape[1:], action_dtype, seed
            )
            buffers.append(frame)
            writers.append(frame)
        else:
            buffer = ReplayBuffer(
                cfg.buffer_size, shape, action_shape, cfg.gamma, obs_dtype, action_dtype, seed
            )
            buffers.append(buffer)
            writers.append(NStepWriter(buffer, cfg.n_step, cfg.gamma) if cfg.n_step > 1 else buffer)
    return SeedReplay(buffers, writers, cfg.batch_size, device)


def available_memory() -> int | None:
    """Bytes of memory this machine can still give (``MemAvailable``), ``None`` if unknown."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def check_memory(needed: int, what: str) -> None:
    """Refuse, before allocating, what cannot fit in the memory available now.

    Raises:
        ConfigError: ``needed`` bytes exceed the available memory.

    Example:
        >>> check_memory(2**80, "a replay buffer")
        Traceback (most recent call last):
        ...
        agents.config.ConfigError: a replay buffer needs 1208925819614629.2 GB; this machine has ...
    """
    available = available_memory()
    if available is not None and needed > available:
        raise ConfigError(
            f"{what} needs {needed / 1e9:.1f} GB; this machine has {available / 1e9:.1f} GB "
            "available (lower --buffer-size or the number of seeds)"
        )


@dataclasses.dataclass
class SeedProgress:
    """One seed's episode and loss counters (saved in its checkpoint)."""

    episode: int = 0
    recent: list[float] = dataclasses.field(default_factory=list)
    loss_sums: dict[str, float] = dataclasses.field(default_factory=dict)
    loss_n: int = 0

    def add_episode(self, ret: float) -> float:
        """Count an episode; returns the mean of the last 100 returns."""
        self.episode += 1
        self.recent = [*self.recent[-99:], ret]
        return sum(self.recent) / len(self.recent)

    def add_losses(self, losses: dict[str, float]) -> None:
        """Count one update's losses."""
        for name, value in losses.items():
            self.loss_sums[name] = self.loss_sums.get(name, 0.0) + value
        self.loss_n += 1

    def take_losses(self) -> dict[str, float | None]:
        """Mean of each loss since the last call (``None`` where no update ran)."""
        means = {k: (v / self.loss_n if self.loss_n else None) for k, v in self.loss_sums.items()}
        self.loss_sums = {k: 0.0 for k in self.loss_sums}
        self.loss_n = 0
        return means


def _unknown_segment(loop: dict[str, Any]) -> dict[str, Any]:
    """The one segment of a checkpoint from before segments were kept: its settings unknown."""
    return {"from_step": 0, "to_step": int(loop["step"]), "wall_time_s": loop["wall_time"]}


class Trainer:
    """One training run of ``algo`` for one or several seeds (fresh or resumed).

    Args:
        algo: ``psadpg`` or ``dqn``.
        cfg: its config; ``cfg.seed`` is the seed when ``seeds`` is not given.
            Ignored on resume (each checkpoint's config is used).
        out_dirs: one run directory per seed (a single path for one seed).
        seeds: the seeds, one per directory (default ``[cfg.seed]``).
        resume: continue from each ``out_dir/checkpoint.pt``.
        overwrite: replace the runs already in ``out_dirs`` (their own files
            only, removed once the env and agents are built).
        progress: show a tqdm progress bar.
        device: ``cpu``, ``cuda`` or ``auto``.
        compile: what goes through ``torch.compile`` (:data:`COMPILE_MODES`):
            ``none``; ``optimizer``, the optimiser steps (their elementwise
            kernels fused: pays once the networks are large, e.g. MinAtar's);
            ``update``, the whole update (graph breaks at ``autograd.grad``).
        tensorboard: a directory for TensorBoard logs (one sub-directory per seed).
        total_steps: on resume, a new ``total_steps`` (extends finished runs or
            shortens unfinished ones); ``None`` keeps the checkpoints' own.

    Example:
        >>> from agents.config import make_config
        >>> Trainer("dqn", make_config("dqn"), ["runs/a", "runs/b"], seeds=[0, 0])
        Traceback (most recent call last):
        ...
        agents.config.ConfigError: seeds must be distinct, got [0, 0]
    """

    def __init__(
        self,
        algo: str,
        cfg: CommonConfig | None,
        out_dirs: str | Path | Sequence[str | Path],
        seeds: Sequence[int] | None = None,
        resume: bool = False,
        overwrite: bool = False,
        progress: bool = True,
        device: str = "cpu",
        compile: str = "none",
        tensorboard: str | Path | None = None,
        total_steps: int | None = None,
    ) -> None:
        self.algo = algo
        dirs = [out_dirs] if isinstance(out_dirs, str | Path) else list(out_dirs)
        self.outs = [Path(d) for d in dirs]
        self.progress = progress
        self.device = resolve_device(device)
        if compile not in COMPILE_MODES:
            raise ConfigError(f"compile must be one of {COMPILE_MODES}, got {compile!r}")
        self.compile = compile
        self.tensorboard = None if tensorboard is None else Path(tensorboard)
        self.new_total = total_steps
        if resume and overwrite:
            raise ConfigError("resume and overwrite exclude each other")
        if not resume and cfg is None:
            raise ConfigError("a config is needed for a fresh run")
        # Claimed (locked) before anything is built; released by run() or on failure here.
        self.claims = claim_run_dirs(
            self.outs,
            "resume" if resume else "overwrite" if overwrite else "fresh",
            clear_now=False,
        )
        try:
            self._build(cfg, seeds, resume)
        except BaseException:
            self.claims.release()
            raise
        self.claims.clear()
        self._stop: int | None = None
        self._past_segments: list[list[dict[str, Any]]] = [[] for _ in self.outs]  # per seed
        self._segment_start = (0, 0.0)  # (step, wall time) where this invocation began

    def _build(self, cfg: CommonConfig | None, seeds: Sequence[int] | None, resume: bool) -> None:
        self.ckpts: list[dict[str, Any]] | None = None
        if resume:
            self.ckpts = [self._load_for_resume(out) for out in self.outs]
            cfgs = [ck["config"] for ck in self.ckpts]
            self._check_lockstep(cfgs)
            cfg, seeds = cfgs[0], [c.seed for c in cfgs]
            if self.new_total is not None:
                cfg = dataclasses.replace(cfg, total_steps=int(self.new_total))
        assert cfg is not None
        seeds = [cfg.seed] if seeds is None else [int(s) for s in seeds]
        if len(seeds) != len(self.outs):
            raise ConfigError(f"{len(seeds)} seeds but {len(self.outs)} run directories")
        if len(set(seeds)) != len(seeds):
            raise ConfigError(f"seeds must be distinct, got {list(seeds)}")
        cfg.validate()
        self.cfg = cfg
        self.seeds = seeds
        self.atari = is_atari(cfg.env_id)
        probe = make_task_env(cfg.env_id)
        self.agent = make_agent(self.algo, cfg, self.seeds, probe, self.device)
        probe.close()
        self.envs = make_seed_envs(cfg.env_id, len(seeds), self.agent.wrap_env, cfg.clip_rewards)
        self.replay = make_replay(self.agent, cfg, self.device)
        self.update = self.agent.update
        if self.compile == "update":
            self.update = torch.compile(self.agent.update)
        elif self.compile == "optimizer":
            for opt in self.agent.optimizers.values():
                opt.step = torch.compile(opt.step)  # type: ignore[method-assign,assignment]

    def _load_for_resume(self, out: Path) -> dict[str, Any]:
        ckpt = load_checkpoint(out / "checkpoint.pt", self.algo)
        metrics = out / "metrics.csv"
        if not metrics.is_file():
            raise CheckpointError(f"{metrics} is missing; cannot resume")
        if metrics.stat().st_size < ckpt["loop"]["metrics_bytes"]:
            raise CheckpointError(f"{metrics} is shorter than the checkpoint records")
        return ckpt

    def _check_lockstep(self, cfgs: Sequence[CommonConfig]) -> None:
        assert self.ckpts is not None
        steps = {ck["loop"]["step"] for ck in self.ckpts}
        if len(steps) > 1:
            raise CheckpointError(
                f"the checkpoints are at different steps {sorted(steps)}; resume each on its own"
            )
        first = dataclasses.replace(cfgs[0], seed=0)
        for out, c in zip(self.outs, cfgs, strict=True):
            if dataclasses.replace(c, seed=0) != first:
                raise CheckpointError(
                    f"{out} was trained with other settings than {self.outs[0]}; "
                    "resume it on its own"
                )

    # --- checkpoints ---------------------------------------------------------
    def _save(
        self,
        step: int,
        obs: np.ndarray,
        progress: list[SeedProgress],
        logs: list[MetricsLog],
        wall: float,
        updates: int,
    ) -> None:
        blobs = []
        for k, seed in enumerate(self.seeds):
            env_state = None
            if not self.atari:
                try:
                    env_state = pickle.dumps(self.envs.envs[k])
                except Exception:  # noqa: BLE001 - unpicklable env: resume starts a new episode
                    env_state = None
            writer = self.replay.writers[k]
            blobs.append(
                encode(
                    {
                        "algo": self.algo,
                        "config": dataclasses.asdict(dataclasses.replace(self.cfg, seed=seed)),
                        "agent": self.agent.state_dict(k),
                        "buffer": self.replay.buffers[k].state_dict(),
                        "writer": writer.state_dict() if isinstance(writer, NStepWriter) else None,
                        "env": env_state,
                        "obs": np.array(obs[k], copy=True),
                        "loop": {
                            "step": step,
                            "wall_time": wall,
                            "updates": updates,
                            "segments": self._segments(k, step, wall),
                            "progress": dataclasses.asdict(progress[k]),
                            "metrics_bytes": logs[k].sync(),
                        },
                    }
                )
            )
        for out, blob in zip(self.outs, blobs, strict=True):
            atomic_write_bytes(out / "checkpoint.pt", blob)

    def _segments(self, k: int, step: int, wall: float) -> list[dict[str, Any]]:
        """Seed k's invocations so far, this one included if it stepped: steps, time, settings."""
        from_step, from_wall = self._segment_start
        if step == from_step:
            return list(self._past_segments[k])
        this = {
            "from_step": from_step,
            "to_step": step,
            "wall_time_s": wall - from_wall,
            "device": str(self.device),
            "compile": self.compile,
            "seeds_in_batch": len(self.seeds),
        }
        return [*self._past_segments[k], this]

    def _on_signal(self, signum: int, frame: Any) -> None:
        if self._stop is None:  # the first signal is the one reported
            self._stop = signum

    # --- setup ---------------------------------------------------------------
    def _start(self) -> tuple[int, np.ndarray, list[SeedProgress], list[MetricsLog], float, int]:
        """Fresh start or restore: (step, obs, progress, logs, wall time, updates)."""
        tb = self.tensorboard
        for out in self.outs:
            out.mkdir(parents=True, exist_ok=True)
        if self.ckpts is None:
            logs = [
                MetricsLog(out / "metrics.csv", None, None if tb is None else tb / out.name)
                for out in self.outs
            ]
            obs, _ = self.envs.reset(seed=list[int | None](self.seeds))
            return 0, obs, [SeedProgress() for _ in self.seeds], logs, 0.0, 0
        ckpts = self.ckpts
        loop = ckpts[0]["loop"]
        self._past_segments = [
            list(ck["loop"].get("segments") or [_unknown_segment(ck["loop"])]) for ck in ckpts
        ]
        try:
            self.agent.load_state_dicts([ck["agent"] for ck in ckpts])
            for k, ck in enumerate(ckpts):
                self.replay.buffers[k].load_state_dict(ck["buffer"])
                writer = self.replay.writers[k]
                if isinstance(writer, NStepWriter) and ck["writer"] is not None:
                    writer.load_state_dict(ck["writer"])
            progress = [SeedProgress(**ck["loop"]["progress"]) for ck in ckpts]
        except (KeyError, RuntimeError, ValueError, TypeError) as exc:
            raise CheckpointError(
                f"checkpoint {self.outs[0]} does not fit its own config: {exc!r}"
            ) from None
        envs = [unpickle_env(ck, out) for ck, out in zip(ckpts, self.outs, strict=True)]
        step = int(loop["step"])
        if all(env is not None for env in envs):
            self.envs.close()
            self.envs = vectorize(envs)
            obs = np.stack([ck["obs"] for ck in ckpts])
        else:
            # The envs' state was not saved (Atari): drop the unfinished episodes.
            for buffer, writer in zip(self.replay.buffers, self.replay.writers, strict=True):
                if isinstance(buffer, FrameReplayBuffer):
                    buffer.abandon_episode()
                elif isinstance(writer, NStepWriter):
                    writer.pending.clear()
            obs, _ = self.envs.reset(seed=[s + 1_000_003 * (step + 1) for s in self.seeds])
        logs = [
            MetricsLog(
                out / "metrics.csv",
                ck["loop"]["metrics_bytes"],
                None if tb is None else tb / out.name,
            )
            for out, ck in zip(self.outs, ckpts, strict=True)
        ]
        return step, obs, progress, logs, float(loop["wall_time"]), int(loop["updates"])

    # --- the loop ------------------------------------------------------------
    def run(self) -> list[dict[str, Any]]:
        """Train every seed to ``total_steps``; returns one summary per seed (also on disk).

        Raises:
            Interrupted: after SIGINT/SIGTERM, once the checkpoints are saved.
        """
        cfg, agent, replay = self.cfg, self.agent, self.replay
        torch.set_num_threads(cfg.torch_threads)
        step, obs, progress, logs, wall, updates = self._start()
        self._segment_start = (step, wall)
        eps_schedule = LinearSchedule(cfg.eps_start, cfg.eps_end, cfg.eps_steps)
        handlers = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        pbar = self._progress_bar(step)
        t0 = time.perf_counter()
        try:
            while step < cfg.total_steps:
                eps = eps_schedule(step)
                actions = agent.act(obs, eps)
                next_obs, rewards, terminated, truncated, infos = self.envs.step(actions)
                done = terminated | truncated
                if agent.surrogate:
                    task = step_info(infos, "task_action")
                    stored = agent.stored_action(task, step_info(infos, "action_probs"))
                else:
                    stored = agent.stored_action(actions, None)
                final_next = next_obs
                if done.any():
                    final_next = next_obs.copy()
                    for k in np.flatnonzero(done):
                        final_next[k] = infos["final_obs"][k]
                replay.add(obs, stored, rewards, final_next, terminated, truncated)
                step += 1
                if done.any():
                    self._log_episodes(infos["final_info"], step, eps, progress, logs, pbar)
                obs = next_obs
                if step >= cfg.learning_starts and step % cfg.train_freq == 0:
                    losses = {name: v.tolist() for name, v in self.update(replay.sample()).items()}
                    updates += 1
                    for i, p in enumerate(progress):
                        p.add_losses({name: values[i] for name, values in losses.items()})
                if step % cfg.target_update == 0:
                    agent.sync_target()
                if pbar is not None:
                    pbar.update(1)
                every = cfg.checkpoint_every
                if step == cfg.total_steps or self._stop is not None or every and step % every == 0:
                    self._save(step, obs, progress, logs, wall + time.perf_counter() - t0, updates)
                if self._stop is not None and step < cfg.total_steps:
                    raise Interrupted(self._stop, step, [o / "checkpoint.pt" for o in self.outs])
            wall += time.perf_counter() - t0  # training only: closing the logs draws plots
        finally:
            for s, h in handlers.items():
                signal.signal(s, h)
            if pbar is not None:
                pbar.close()
            for log in logs:
                log.close()
            self.claims.release()
        return [self._summary(k, step, progress[k], wall, updates) for k in range(len(self.seeds))]

    def _log_episodes(
        self,
        final_info: dict[str, Any],
        step: int,
        eps: float,
        progress: list[SeedProgress],
        logs: list[MetricsLog],
        pbar: Any,
    ) -> None:
        """One metrics row for each seed whose episode ended at ``step``."""
        stats = final_info["episode"]
        for k in np.flatnonzero(final_info["_episode"]):
            ret, length = float(stats["r"][k]), int(stats["l"][k])
            mean100 = progress[k].add_episode(ret)
            means = progress[k].take_losses()
            loss, actor_loss = means.get("loss"), means.get("actor_loss")
            logs[k].episode(step, progress[k].episode, ret, length, mean100, eps, loss, actor_loss)
            logs[k].scalars(step, {n: v for n, v in means.items() if v is not None})
        if pbar is not None:
            mean = np.mean([sum(p.recent) / len(p.recent) for p in progress if p.recent])
            pbar.set_postfix(mean100=f"{mean:.1f}", eps=f"{eps:.3f}", refresh=False)

    def _progress_bar(self, step: int) -> Any:
        if not self.progress:
            return None
        from tqdm import tqdm  # type: ignore[import-untyped]

        seeds = f"{len(self.seeds)} seeds" if len(self.seeds) > 1 else f"seed {self.seeds[0]}"
        return tqdm(
            total=self.cfg.total_steps,
            initial=step,
            unit="step",
            dynamic_ncols=True,
            mininterval=1.0,
            desc=f"{self.algo} {self.cfg.env_id} {seeds}",
            file=sys.stderr,
        )

    def _summary(
        self, k: int, step: int, progress: SeedProgress, wall: float, updates: int
    ) -> dict[str, Any]:
        cfg = dataclasses.replace(self.cfg, seed=self.seeds[k])
        recent = progress.recent
        summary = {
            "algo": self.algo,
            "env_id": cfg.env_id,
            "seed": cfg.seed,
            "total_steps": step,
            "episodes": progress.episode,
            "final_mean_return_100": (sum(recent) / len(recent)) if recent else None,
            # over all segments of a resumed run (training time only, setup excluded),
            # per seed; the batch as a whole made seeds_in_batch times as many
            "env_steps_per_s": step / wall if wall > 0 else None,
            "wall_time_s": wall,
            "updates": updates,
            "complete": step >= cfg.total_steps,
            "seeds_in_batch": len(self.seeds),
            "device": str(self.device),
            "compile": self.compile,
            # one entry per invocation (a resumed run has several); device and
            # compile above are the last one's
            "segments": self._segments(k, step, wall),
            "config": dataclasses.asdict(cfg),
            "versions": versions(),
        }
        (self.outs[k] / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        return summary


__all__ = [
    "COMPILE_MODES",
    "DEVICES",
    "DeviceError",
    "Interrupted",
    "SeedProgress",
    "Trainer",
    "make_agent",
    "make_replay",
    "resolve_device",
]
