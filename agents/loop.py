"""The training loop shared by PSADPG and DQN: K seeds in lockstep, one process.

Each seed has its own env, replay, exploration generator, networks and optimiser state;
they share only the clock, and seed s in a batch starts exactly as seed s trained alone.
Each writes its own run directory, with checkpoints every ``checkpoint_every`` steps, at
the end and on SIGINT/SIGTERM. Atari emulators do not pickle: a resumed Atari run starts
new episodes.
"""

from __future__ import annotations

import dataclasses
import json
import signal
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from agents import checkpoint
from agents.base import Agent, make_agent
from agents.config import CommonConfig, ConfigError, check_seeds
from agents.envs import is_atari, make_seed_envs, make_task_env, step_info
from agents.metrics import MetricsLog
from agents.networks import is_image_space
from agents.progress import LoopState
from agents.replay import FrameReplayBuffer, NStepWriter, ReplayBuffer, SeedReplay
from agents.rundir import Mode, claim_run_dirs
from agents.schedules import LinearSchedule

__all__ = ["COMPILE_MODES", "DEVICES", "DeviceError", "Interrupted", "Trainer", "make_agent"]
__all__ += ["make_replay", "resolve_compile", "resolve_device"]

DEVICES = ("auto", "cpu", "cuda")
#: What ``saei-train --compile`` puts through ``torch.compile`` (``auto``: :func:`resolve_compile`).
COMPILE_MODES = ("none", "optimizer", "update", "auto")
#: ``auto`` compiles the update for runs of at least this many updates: past the
#: break-even of its compile time measured in ``benchmarks/throughput.py``.
AUTO_COMPILE_UPDATES = 20_000
#: ``torch.compile`` settings of the one-graph update, by whether it runs on CUDA. The CPU
#: graph's kernels are called from generated C++ (``cpp_wrapper``): 2.7x faster per DQN
#: update here, for a longer first compile. On CUDA it is replayed as a CUDA graph.
GRAPH_OPTIONS: dict[bool, dict[str, Any]] = {
    False: {"options": {"cpp_wrapper": True}},
    True: {"mode": "reduce-overhead"},
}


class DeviceError(ValueError):
    """The requested device is not available here."""


class Interrupted(Exception):
    """Training stopped on a signal after saving the checkpoints."""

    def __init__(self, signum: int, step: int, paths: Sequence[Path]) -> None:
        where = ", ".join(map(str, paths))
        super().__init__(
            f"interrupted by signal {signum} at step {step}; checkpoint saved to {where}"
        )
        self.signum, self.step = signum, step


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


def check_memory(needed: int, what: str) -> None:
    """Refuse, before allocating, what cannot fit in the memory available now (``MemAvailable``).

    Example:
        >>> check_memory(2**80, "a replay buffer")
        Traceback (most recent call last):
        ...
        agents.config.ConfigError: a replay buffer needs 1208925819614629.2 GB; this machine has ...
    """
    try:
        meminfo = Path("/proc/meminfo").read_text().splitlines()
    except OSError:  # not Linux: unknown, so nothing is refused
        meminfo = []
    for line in meminfo:
        if line.startswith("MemAvailable:") and needed > (available := int(line.split()[1]) * 1024):
            raise ConfigError(
                f"{what} needs {needed / 1e9:.1f} GB; this machine has {available / 1e9:.1f} GB "
                "available (lower --buffer-size or the number of seeds)"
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
    shape, action_shape = tuple(agent.obs_space.shape or ()), agent.stored_action_shape()
    action_dtype = np.dtype(np.int64 if agent.algo == "dqn" else np.float32)
    frames = is_image_space(agent.obs_space) and agent.obs_space.dtype == np.uint8
    # Float observations are kept as float32, others in their own dtype (MinAtar's bool: 1 byte).
    obs_dtype = np.dtype(agent.obs_space.dtype or np.float32)
    obs_dtype = np.dtype(np.float32) if obs_dtype.kind == "f" else obs_dtype
    per_transition = int(np.prod(action_shape)) * action_dtype.itemsize + (
        int(np.prod(shape[1:])) + 10  # the frame once, flags
        if frames
        else 2 * obs_dtype.itemsize * int(np.prod(shape)) + 12  # obs, next obs, 3 floats
    )
    n = f"{cfg.buffer_size} transitions"
    check_memory(per_transition * cfg.buffer_size * agent.k, f"{agent.k} replay buffer(s) of {n}")
    size, gamma = cfg.buffer_size, cfg.gamma
    if frames:
        if cfg.n_step != 1:
            raise ConfigError(f"n_step must be 1 with the Atari frame buffer, got {cfg.n_step}")
        stacks = [
            FrameReplayBuffer(size, action_shape, gamma, shape[0], shape[1:], action_dtype, seed)
            for seed in agent.seeds
        ]
        return SeedReplay(stacks, stacks, cfg.batch_size, device)
    buffers = [
        ReplayBuffer(size, shape, action_shape, gamma, obs_dtype, action_dtype, seed)
        for seed in agent.seeds
    ]
    writers = [NStepWriter(b, cfg.n_step, gamma) if cfg.n_step > 1 else b for b in buffers]
    return SeedReplay(buffers, writers, cfg.batch_size, device)


def compiled_update(agent: Agent, mode: str) -> Callable[[Any], dict[str, torch.Tensor]]:
    """``agent.update``, with what ``mode`` (:data:`COMPILE_MODES`) names through ``torch.compile``.

    ``update``: all of :meth:`~agents.base.Agent.learn` as one graph; ``optimizer``: the
    optimiser steps alone; ``none``: eager.

    Example:
        >>> from agents.config import make_config
        >>> agent = make_agent("dqn", make_config("dqn"), [0], make_task_env("CartPole-v1"))
        >>> compiled_update(agent, "none") == agent.update
        True
    """
    if mode == "optimizer":
        agent.optimizer_step = torch.compile(agent.optimizer_step)
    if mode == "update":
        options = GRAPH_OPTIONS[agent.device.type == "cuda"]
        graph = torch.compile(agent.learn, fullgraph=True, **options)
        warm = [False]

        def learn(batch: Any, *inputs: torch.Tensor) -> dict[str, torch.Tensor]:
            if not warm[0]:  # the first call compiles, guarded as usual
                warm[0] = True
                return graph(batch, *inputs)
            # Later calls run the one graph without re-checking its guards (about 120 us per
            # PSADPG update here): nothing the graph reads changes shape or kind in a run.
            with torch.compiler.set_stance(skip_guard_eval_unsafe=True):
                return graph(batch, *inputs)

        agent.learn = learn  # type: ignore[method-assign]
    return agent.update


def resolve_compile(mode: str, cfg: CommonConfig, step: int = 0) -> str:
    """The compile mode of a run of ``cfg`` from ``step``: ``auto`` resolved, others kept.

    ``auto`` is ``update`` with at least :data:`AUTO_COMPILE_UPDATES` updates left, else ``none``.

    Example:
        >>> from agents.config import make_config
        >>> cfg = make_config("psadpg")
        >>> resolve_compile("auto", cfg), resolve_compile("none", cfg)
        ('update', 'none')
        >>> resolve_compile("auto", make_config("psadpg", total_steps=20_000))
        'none'
    """
    if mode != "auto":
        return mode
    updates = max(0, cfg.total_steps - max(step, cfg.learning_starts)) // cfg.train_freq
    return "update" if updates >= AUTO_COMPILE_UPDATES else "none"


class Trainer:
    """One training run of ``algo`` for one or several seeds (fresh or resumed).

    The run directories are claimed (locked) before anything is built, and released when
    :meth:`run` ends or building fails.

    Args:
        algo: a name of :data:`agents.config.REGISTRY`.
        cfg: its config (``cfg.seed`` the default seed); on resume, the checkpoints' is used.
        out_dirs: one run directory per seed (a single path for one seed).
        seeds: the seeds, one per directory (default ``[cfg.seed]``).
        resume: continue from each ``out_dir/checkpoint.pt``.
        overwrite: replace the runs in ``out_dirs`` (their own files, once the agents are built).
        compile: what goes through ``torch.compile`` (:data:`COMPILE_MODES`).
        tensorboard: a directory for TensorBoard logs (one sub-directory per seed).
        total_steps: on resume, a new ``total_steps``; ``None`` keeps the checkpoints' own.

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
        self.algo, self.progress, self.device = algo, progress, resolve_device(device)
        self.outs = [
            Path(d) for d in ([out_dirs] if isinstance(out_dirs, str | Path) else out_dirs)
        ]
        self.tensorboard = None if tensorboard is None else Path(tensorboard)
        if compile not in COMPILE_MODES:
            raise ConfigError(f"compile must be one of {COMPILE_MODES}, got {compile!r}")
        if resume and overwrite:
            raise ConfigError("resume and overwrite exclude each other")
        if not resume and cfg is None:
            raise ConfigError("a config is needed for a fresh run")
        mode: Mode = "resume" if resume else "overwrite" if overwrite else "fresh"
        self.claims = claim_run_dirs(self.outs, mode)
        try:
            self.ckpts = checkpoint.load_batch(self.outs, algo) if resume else None
            if self.ckpts is not None:
                cfg, seeds = self.ckpts[0]["config"], [ck["config"].seed for ck in self.ckpts]
                if total_steps is not None:
                    cfg = dataclasses.replace(cfg, total_steps=int(total_steps))
            assert cfg is not None
            self.cfg, self.seeds = cfg, [cfg.seed] if seeds is None else [int(s) for s in seeds]
            if len(self.seeds) != len(self.outs):
                raise ConfigError(f"{len(self.seeds)} seeds but {len(self.outs)} run directories")
            check_seeds(self.seeds)
            cfg.validate()
            probe = make_task_env(cfg.env_id)
            self.agent = make_agent(algo, cfg, self.seeds, probe, self.device)
            probe.close()
            wrap = self.agent.wrap_env
            self.envs = make_seed_envs(cfg.env_id, len(self.seeds), wrap, cfg.clip_rewards)
            self.replay = make_replay(self.agent, cfg, self.device)
            step = 0 if self.ckpts is None else int(self.ckpts[0]["loop"]["step"])
            self.compile = resolve_compile(compile, cfg, step)
            self.update = compiled_update(self.agent, self.compile)
        except BaseException:
            self.claims.release()
            raise
        self.claims.clear()
        # The signal handler is a C function, a dict's __setitem__ (signum -> frame, in the
        # order they came): a Python one would run as a frame of its own inside the compiled
        # update, where the skip_guard_eval_unsafe stance stops the run ("Recompilation
        # triggered") instead of letting the handler run.
        self._signals: dict[int, Any] = {}

    def _start(self) -> tuple[LoopState, np.ndarray, list[MetricsLog]]:
        """Fresh start or restore: (state, obs, logs)."""
        k = len(self.seeds)
        settings = {"device": str(self.device), "compile": self.compile, "seeds_in_batch": k}
        sizes: list[int | None] = [None] * k
        if self.ckpts is None:
            obs, _ = self.envs.reset(seed=list[int | None](self.seeds))
            state = LoopState.fresh(k, settings)
        else:
            parts = self.ckpts, self.outs, self.agent, self.replay, self.envs, settings
            state, self.envs, obs = checkpoint.restore(*parts)
            sizes = [ck["loop"]["metrics_bytes"] for ck in self.ckpts]
        tb, stats = self.tensorboard, self.agent.episode_stats
        logs = [
            MetricsLog(out / "metrics.csv", size, None if tb is None else tb / out.name, stats)
            for out, size in zip(self.outs, sizes, strict=True)
        ]
        return state, obs, logs

    def _save(self, state: LoopState, obs: np.ndarray, logs: list[MetricsLog]) -> None:
        state.clock()  # the records' training time: this checkpoint's writing excluded
        atari = is_atari(self.cfg.env_id)

        def blob(k: int) -> bytes:
            cfg, env = dataclasses.replace(self.cfg, seed=self.seeds[k]), self.envs.envs[k]
            loop = state.record(k, logs[k].sync())
            return checkpoint.seed_checkpoint(
                self.algo, cfg, self.agent, self.replay, k, None if atari else env, obs[k], loop
            )

        checkpoint.save_batch(self.outs, blob)

    def run(self) -> list[dict[str, Any]]:
        """Train every seed to ``total_steps``; returns one summary per seed (also on disk).

        Raises:
            Interrupted: after SIGINT/SIGTERM, once the checkpoints are saved.
            CheckpointError: a checkpoint or summary could not be written
                (the batch's last checkpoints stay).
        """
        cfg, agent, replay = self.cfg, self.agent, self.replay
        torch.set_num_threads(cfg.torch_threads)
        state, obs, logs = self._start()
        eps_schedule = LinearSchedule(cfg.eps_start, cfg.eps_end, cfg.eps_steps)
        stops = (signal.SIGINT, signal.SIGTERM)
        handlers = {s: signal.signal(s, self._signals.__setitem__) for s in stops}
        pbar = None
        if self.progress:
            from tqdm import tqdm  # type: ignore[import-untyped]

            seeds = f"{len(self.seeds)} seeds" if len(self.seeds) > 1 else f"seed {self.seeds[0]}"
            desc, total = f"{self.algo} {cfg.env_id} {seeds}", cfg.total_steps
            pbar = tqdm(
                desc=desc,
                total=total,
                initial=state.step,
                unit="step",
                dynamic_ncols=True,
                mininterval=1.0,
                file=sys.stderr,
            )
        try:
            while state.step < cfg.total_steps:
                eps = eps_schedule(state.step)
                actions = agent.act(obs, eps)
                state.add_stats(agent.act_stats())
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
                state.step += 1
                step = state.step
                if done.any():
                    state.log_episodes(infos["final_info"], eps, logs)
                    if pbar is not None:
                        mean100 = f"{state.mean_return():.1f}"
                        pbar.set_postfix(mean100=mean100, eps=f"{eps:.3f}", refresh=False)
                obs = next_obs
                if step >= cfg.learning_starts and step % cfg.train_freq == 0:
                    losses = {name: v.tolist() for name, v in self.update(replay.sample()).items()}
                    state.updates += 1
                    state.add_losses(losses)
                if step % cfg.target_update == 0:
                    agent.sync_target()
                if pbar is not None:
                    pbar.update(1)
                every, stop = cfg.checkpoint_every, next(iter(self._signals), None)  # the first
                if step == cfg.total_steps or stop is not None or every and step % every == 0:
                    self._save(state, obs, logs)
                if stop is not None and step < cfg.total_steps:
                    raise Interrupted(stop, step, [o / checkpoint.CHECKPOINT for o in self.outs])
            return [self._summary(k, state) for k in range(len(self.seeds))]
        finally:
            for s, h in handlers.items():
                signal.signal(s, h)
            if pbar is not None:
                pbar.close()
            for log in logs:
                log.close()
            self.claims.release()

    def _summary(self, k: int, state: LoopState) -> dict[str, Any]:
        cfg = dataclasses.replace(self.cfg, seed=self.seeds[k])
        summary = {
            "algo": self.algo,
            "env_id": cfg.env_id,
            "seed": cfg.seed,
            **state.summary(k, cfg.total_steps),
            "config": dataclasses.asdict(cfg),
            "versions": checkpoint.versions(),
        }
        checkpoint.write_run_file(
            self.outs[k] / "summary.json", (json.dumps(summary, indent=2) + "\n").encode()
        )
        return summary
