"""MinAtar, five games: PSADPG vs DQN (the paper's Atari claims at CPU scale), resumable.

Parts (``--learners``), each learner's seeds batched in one process:

- ``psadpg`` (one-hot critic input) and ``dqn``: 5 seeds, all five games, the
  MinAtar preset of :func:`agents.config.minatar_overrides`;
- ``psadpg-icl``: PSADPG with DA-AC's interpolated critic learning
  (``--store interpolated``), 3 seeds, all five games;
- outside anchors, one process per seed, 3 seeds on Breakout and
  SpaceInvaders: ``sb3-dqn`` (SB3 DQN on the raw env, MinAtar's settings and
  network) and ``sb3-td3`` (SB3 TD3 through ``saei.SurrogateProbabilityEnv``
  with ``OneHotReplayBuffer``, the same torso, optimiser and replay settings);
- a probe, run only when named: ``sb3-sac``, SB3 SAC set up as ``sb3-td3``
  (its entropy coefficient learned by Adam from 1, SB3's default): does an
  entropy-regularised learner escape the bounds TD3's actor saturates at?

Every run goes to ``--frames`` frames (agent steps; MinAtar has no frame
skip). Re-running the same command extends the same runs: unfinished or
shorter runs are resumed from their checkpoints (``saei-train --resume
--total-steps FRAMES``; SB3 runs save model + replay every
``--checkpoint-every`` steps), finished ones are skipped. Each final policy
is evaluated greedily and sampled (``--eval-episodes``); then the runs of the
games and learners asked for are aggregated at their equal budget: a table
with the stability measures and the two claims is printed, the numbers go to
``OUT/results-<figure name>.json`` and the learning curves with seed bands to
``--figure`` (default ``OUT/minatar.png``). The wall time of each part is
printed and kept in ``OUT/timings.json``. Our learners train with
``saei-train --compile optimizer`` (``--compile``).

Each invocation first prints its plan: the parts and the hours they need at
the rates measured here (:data:`SECONDS_PER_100K`). ``--jobs N`` runs N parts
at once, each its own process with one torch thread (one per core), longest
first, their output in ``OUT/logs/``. Ctrl-C or SIGTERM stops the benchmark
with every run's checkpoint saved where it stopped (an SB3 run's between two
steps). An SB3 checkpoint survives even SIGKILL: its state.json names the
files written before it, each fsynced and moved into place atomically. A
part still running :data:`SAVE_GRACE_S` seconds after the interrupt (hung)
is killed with the processes it started; its last checkpoint stands.

    python benchmarks/learning_minatar.py --frames 500000 --jobs 2   # everything, 2 cores
    python benchmarks/learning_minatar.py --games Breakout --learners psadpg dqn --frames 20000
    python benchmarks/learning_minatar.py --report-only --learners psadpg dqn \
        --figure docs/minatar.png                                    # aggregate what exists
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import fcntl
import functools
import io
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

# This checkout ahead of any installed copy (its `python -m agents.train`
# subprocesses run from the working directory alike).
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.checkpoint import atomic_write_bytes  # noqa: E402
from agents.loop import COMPILE_MODES  # noqa: E402

GAMES = ("Breakout", "Asterix", "Freeway", "Seaquest", "SpaceInvaders")
LEARNERS = ("psadpg", "dqn", "psadpg-icl", "sb3-dqn", "sb3-td3")
PROBES = ("sb3-sac",)  # beyond the plan: only when named in --learners
SEEDS = {"psadpg": 5, "dqn": 5, "psadpg-icl": 3, "sb3-dqn": 3, "sb3-td3": 3, "sb3-sac": 3}
SB3_GAMES = ("Breakout", "SpaceInvaders")
LABELS = {
    "psadpg": "PSADPG (one-hot)",
    "dqn": "DQN",
    "psadpg-icl": "PSADPG + ICL",
    "sb3-dqn": "SB3 DQN",
    "sb3-td3": "SB3 TD3 + OneHotReplayBuffer",
    "sb3-sac": "SB3 SAC + OneHotReplayBuffer",
}
WINDOW = 100  # episodes in the running mean


def env_id(game: str) -> str:
    return f"MinAtar/{game}-v1"


def run_dirs(out: Path, learner: str, game: str, seeds: list[int]) -> list[Path]:
    algo = "dqn" if learner == "dqn" else "psadpg"
    if learner.startswith("sb3"):
        return [out / learner / f"{learner}-{game}-seed{s}" for s in seeds]
    return [out / learner / f"{algo}-MinAtar-{game}-v1-seed{s}" for s in seeds]


def steps_done(run: Path) -> int:
    """Steps a finished stage reached (summary.json); 0 when none finished yet."""
    path = run / "summary.json"
    if not path.is_file():
        return 0
    return int(json.loads(path.read_text()).get("total_steps", 0))


# --- the plan -------------------------------------------------------------------
#: Wall seconds per 100000 frames of one part (its default seeds; SB3: one
#: seed), measured here with two parts on the two cores (docs/minatar.md,
#: "Budget"): the plan's estimate, and the order in which ``--jobs`` starts
#: parts (longest first).
SECONDS_PER_100K = {
    "psadpg": 1620,
    "dqn": 950,
    "psadpg-icl": 1100,
    "sb3-dqn": 350,
    "sb3-td3": 1000,
    "sb3-sac": 1100,  # 0 -> 100000 on Breakout: 1076 to 1534 s, 3 to 4 processes on 2 cores
}


@dataclasses.dataclass(frozen=True)
class Part:
    """One process of the benchmark: a learner's seeds on one game (SB3: one seed)."""

    learner: str
    game: str
    seeds: tuple[int, ...]

    def name(self) -> str:
        seeds = f"{len(self.seeds)} seeds" if len(self.seeds) > 1 else f"seed {self.seeds[0]}"
        return f"{self.learner} {self.game} {seeds}"

    def timing_key(self, frames: int) -> str:
        """Its entry in ``OUT/timings.json`` for a stage to ``frames``."""
        return f"{self.name()} to {frames} frames (+ eval)"


def plan(args: argparse.Namespace) -> list[Part]:
    """The parts the games, learners and seeds asked for make (SB3 only on SB3_GAMES)."""
    parts = []
    for game in args.games:
        for learner in args.learners:
            if learner.startswith("sb3") and game not in SB3_GAMES:
                continue
            seeds = tuple(args.seeds or range(SEEDS[learner]))
            if learner.startswith("sb3"):  # SB3 trains one seed per process
                parts += [Part(learner, game, (s,)) for s in seeds]
            else:
                parts.append(Part(learner, game, seeds))
    return parts


def remaining_seconds(part: Part, args: argparse.Namespace) -> float:
    """Estimated wall time to take ``part`` from where its runs stand to ``--frames``.

    From the least advanced seed (its last logged episode or checkpoint), at
    :data:`SECONDS_PER_100K` scaled linearly with the seeds in the part (an
    upper bound: batched seeds share the per-step overhead).
    """
    done = min(reached(d) for d in run_dirs(args.out, part.learner, part.game, [*part.seeds]))
    frames: int = args.frames
    scale = len(part.seeds) / (1 if part.learner.startswith("sb3") else SEEDS[part.learner])
    return max(frames - done, 0) / 100_000 * SECONDS_PER_100K[part.learner] * scale


def plan_line(left: list[float], frames: int, jobs: int) -> str:
    """The ``[plan]`` line: how many parts are left and the hours they need.

    >>> plan_line([0.0, 3600.0, 1800.0], 500_000, 2)
    '[plan] 2 of 3 parts left to 500000 frames: about 1.5 h of one core ... 1.0 h with --jobs 2'
    """
    hours, wall = sum(left) / 3600, max([sum(left) / jobs, *left]) / 3600
    n_left = sum(seconds > 0 for seconds in left)
    return (
        f"[plan] {n_left} of {len(left)} parts left to {frames} frames: about {hours:.1f} h "
        f"of one core at the measured rates, at least {wall:.1f} h with --jobs {jobs}"
    )


def run_part(part: Part, args: argparse.Namespace) -> float | None:
    """Train ``part`` to ``--frames`` and evaluate it; its wall time (None: was done)."""
    start = time.perf_counter()
    if part.learner.startswith("sb3"):
        trained = train_sb3(part.learner, part.game, part.seeds[0], args)
    else:
        trained = train_ours(part.learner, part.game, [*part.seeds], args)
    for d in run_dirs(args.out, part.learner, part.game, [*part.seeds]):
        evaluate_run(part.learner, part.game, d, args.eval_episodes)
    if not trained:
        return None
    seconds = time.perf_counter() - start
    key = part.timing_key(args.frames)
    print(f"[time] {key}: {seconds:.0f} s", flush=True)
    record_timing(args.out / "timings.json", key, seconds)
    return seconds


def run_parallel(parts: list[Part], args: argparse.Namespace) -> list[Part]:
    """Run ``parts`` as ``--jobs`` child invocations at a time, longest first; the failed ones.

    Each child is this script on one part (``--no-report``), its output in
    ``OUT/logs/``, in a process group of its own with its ``saei-train``. On
    Ctrl-C or SIGTERM every running child gets SIGINT (once: the terminal's
    reaches this process only) and is waited for (each saves its checkpoints
    where it stopped).
    """
    logs = args.out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    pending = sorted(parts, key=lambda p: -remaining_seconds(p, args))
    running: dict[Part, subprocess.Popen[bytes]] = {}
    failed = []
    try:
        while pending or running:
            while pending and len(running) < args.jobs:
                part = pending.pop(0)
                log = logs / f"{part.learner}-{part.game}-seeds{'-'.join(map(str, part.seeds))}.log"
                argv = [sys.executable, str(Path(__file__).resolve()), "--no-report"]
                argv += ["--games", part.game, "--learners", part.learner]
                argv += ["--seeds", *map(str, part.seeds), "--frames", str(args.frames)]
                argv += ["--checkpoint-every", str(args.checkpoint_every)]
                argv += ["--eval-episodes", str(args.eval_episodes), "--compile", args.compile]
                argv += ["--out", str(args.out)]
                with open(log, "ab") as fh:  # its own process group: see wait_out
                    running[part] = subprocess.Popen(
                        argv, stdout=fh, stderr=subprocess.STDOUT, process_group=0
                    )
                print(f"[start] {part.name()} -> {log}", flush=True)
            time.sleep(1.0)
            for part, proc in list(running.items()):
                if (rc := proc.poll()) is not None:
                    del running[part]
                    print(
                        f"[{'done' if rc == 0 else f'failed, exit {rc}'}] {part.name()}", flush=True
                    )
                    if rc != 0:
                        failed.append(part)
    except KeyboardInterrupt:
        wait_out(list(running.values()))
        raise
    return failed


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt  # SIGTERM ends a benchmark the way Ctrl-C does


# --- our learners ---------------------------------------------------------------
def train_ours(learner: str, game: str, seeds: list[int], args: argparse.Namespace) -> float:
    dirs = run_dirs(args.out, learner, game, seeds)
    if all(steps_done(d) >= args.frames for d in dirs):
        return 0.0
    algo = "dqn" if learner == "dqn" else "psadpg"
    argv = [sys.executable, "-m", "agents.train", algo, "--env", env_id(game)]
    argv += ["--seeds", *map(str, seeds), "--out", str(args.out / learner)]
    argv += ["--total-steps", str(args.frames), "--no-progress", "--compile", args.compile]
    if all((d / "checkpoint.pt").is_file() for d in dirs):
        argv += ["--resume"]
    else:
        argv += ["--checkpoint-every", str(args.checkpoint_every)]
        if learner == "psadpg-icl":
            argv += ["--store", "interpolated"]
    print("$", " ".join(argv[1:]), flush=True)
    start = time.perf_counter()
    if (rc := run_to_end(argv)) != 0:
        raise subprocess.CalledProcessError(rc, argv)
    return time.perf_counter() - start


def run_to_end(argv: list[str], **popen: Any) -> int:
    """Run ``argv`` to its end; its exit status.

    On Ctrl-C or SIGTERM here the child gets SIGINT and is waited for, so that
    ``saei-train`` saves its checkpoints (``subprocess.run`` would kill it
    0.25 s later, mid-save), then the interrupt goes on.
    """
    proc = subprocess.Popen(argv, **popen)
    try:
        return proc.wait()
    except KeyboardInterrupt:
        wait_out([proc])
        raise


#: How long an interrupted child may take to save and exit before it is killed.
SAVE_GRACE_S = 300.0


def wait_out(procs: list[subprocess.Popen[bytes]], grace_s: float | None = None) -> None:
    """Send ``procs`` SIGINT and wait for them to save and exit, deaf to further interrupts.

    ``saei-train`` reports the first of several signals, so a SIGINT it also
    got from the terminal does no harm. Whatever is still running ``grace_s``
    seconds later (default :data:`SAVE_GRACE_S`; hung) is killed with its
    process group, when it leads one (``run_parallel``'s children and their
    ``saei-train``), so nothing is left behind. That loses nothing committed:
    every checkpoint file is written atomically, so the last one stands.
    """
    previous = {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT, signal.SIGTERM)}
    grace = SAVE_GRACE_S if grace_s is None else grace_s
    deadline = time.monotonic() + grace
    try:
        for proc in procs:
            proc.send_signal(signal.SIGINT)
        for proc in procs:
            try:
                proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    if os.getpgid(proc.pid) == proc.pid:
                        os.killpg(proc.pid, signal.SIGKILL)
                    else:
                        proc.kill()
                proc.wait()
                print(
                    f"[killed] pid {proc.pid} had not exited {grace:.0f} s after SIGINT; "
                    "its last checkpoint stands",
                    file=sys.stderr,
                    flush=True,
                )
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


# --- SB3 anchors ----------------------------------------------------------------
def sb3_class(learner: str) -> Any:
    """The SB3 algorithm class behind an ``sb3-*`` learner.

    Example:
        >>> sb3_class("sb3-sac").__name__
        'SAC'
    """
    import stable_baselines3

    return getattr(stable_baselines3, learner.removeprefix("sb3-").upper())


def sb3_model(learner: str, game: str, seed: int) -> Any:
    import gymnasium as gym
    import torch
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    import saei
    from agents.config import RMSPROP_ALPHA, RMSPROP_CENTERED, RMSPROP_EPS, minatar_overrides
    from agents.envs import make_task_env
    from saei.integrations.sb3 import OneHotReplayBuffer

    class MinAtarTorso(BaseFeaturesExtractor):
        """MinAtar's conv: 16 3x3 filters, stride 1, ReLU, flattened."""

        def __init__(self, space: gym.spaces.Box) -> None:
            c, h, w = space.shape
            super().__init__(space, 16 * (h - 2) * (w - 2))
            self.conv = torch.nn.Conv2d(c, 16, 3, 1)

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return torch.relu(self.conv(x.float())).flatten(1)

    o = minatar_overrides()
    policy_kwargs = {
        "features_extractor_class": MinAtarTorso,
        "net_arch": [o["hidden"]],
        "optimizer_class": torch.optim.RMSprop,
        "optimizer_kwargs": {
            "alpha": RMSPROP_ALPHA,
            "eps": RMSPROP_EPS,
            "centered": RMSPROP_CENTERED,
        },
        "normalize_images": False,
    }
    common = {
        "learning_rate": o["lr"],
        "buffer_size": o["buffer_size"],
        "batch_size": o["batch_size"],
        "learning_starts": o["learning_starts"],
        "gamma": o["gamma"],
        "train_freq": 1,
        "gradient_steps": 1,
        "seed": seed,
        "device": "cpu",
        "policy_kwargs": policy_kwargs,
    }
    task = gym.wrappers.RecordEpisodeStatistics(make_task_env(env_id(game)))
    if learner == "sb3-dqn":
        return sb3_class(learner)(
            "MlpPolicy",
            task,
            target_update_interval=o["target_update"],  # epsilon: train_sb3 sets the schedule
            max_grad_norm=1e10,  # MinAtar does not clip gradients
            **common,
        )
    return sb3_class(learner)(
        "MlpPolicy",
        saei.SurrogateProbabilityEnv(task),
        replay_buffer_class=OneHotReplayBuffer,
        **common,
    )


def _epsilon(step: int) -> float:
    from agents.config import minatar_overrides
    from agents.schedules import LinearSchedule

    o = minatar_overrides()
    return LinearSchedule(o["eps_start"], o["eps_end"], o["eps_steps"])(step)


def _epsilon_at(progress_remaining: float, frames: int) -> float:
    """MinAtar's epsilon at the frame SB3's ``progress_remaining`` stands for.

    ``learn()`` runs to ``frames`` (``reset_num_timesteps=False``), so SB3's
    progress is ``1 - num_timesteps / frames``. SB3's DQN sets its
    ``exploration_rate`` from ``exploration_schedule`` after every step (a
    callback setting it is overwritten), so the schedule itself is replaced.
    """
    return _epsilon(round((1.0 - progress_remaining) * frames))


def drop_uncommitted(run: Path, state: dict[str, Any]) -> None:
    """Remove the SB3 checkpoint files of ``run`` that ``state`` (its state.json) does not name.

    Those are the files a save left half-written (``*.tmp``) or wrote before
    its commit, and the commits before this one.
    """
    keep = {state["model"], state["replay"]}
    for path in [*run.glob("*.tmp"), *run.glob("model-*.zip"), *run.glob("replay-*.pkl")]:
        if path.name not in keep:
            path.unlink()


def train_sb3(learner: str, game: str, seed: int, args: argparse.Namespace) -> float:
    from stable_baselines3.common.callbacks import BaseCallback

    (run,) = run_dirs(args.out, learner, game, [seed])
    if steps_done(run) >= args.frames:
        return 0.0
    run.mkdir(parents=True, exist_ok=True)
    lock = open(run / ".sb3.lock", "w")  # noqa: SIM115 - held until this process ends
    try:  # released by the kernel whenever this process ends, SIGKILL included
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        sys.exit(f"{run} is in use by another run of this benchmark")
    cls = sb3_class(learner)
    state_path = run / "state.json"
    model = sb3_model(learner, game, seed)
    metrics = run / "metrics.csv"
    if state_path.is_file():
        state = json.loads(state_path.read_text())
        drop_uncommitted(run, state)
        model = cls.load(run / state["model"], env=model.get_env(), device="cpu")
        model.load_replay_buffer(run / state["replay"])
        with open(metrics, "r+b") as fh:  # rows after the checkpoint are recomputed
            fh.truncate(state["metrics_bytes"])
        episode, wall = state["episode"], state["wall_time"]
    else:
        metrics.write_text("step,episode,return,length\n")
        episode, wall = 0, 0.0
    if learner == "sb3-dqn":  # MinAtar's schedule by frames, whatever the stage
        model.exploration_schedule = functools.partial(_epsilon_at, frames=args.frames)
    t0 = time.perf_counter()

    class Stop(Exception):
        """Ends ``learn()`` between two steps (raised from the callback)."""

    class Save(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.episode = episode
            self.committed = model.num_timesteps if state_path.is_file() else None
            self.fh = open(metrics, "a")  # noqa: SIM115

        def save(self) -> None:
            """model-STEP.zip and replay-STEP.pkl, then state.json naming them:
            the commit. Each file is written aside, fsynced and moved in place
            (``atomic_write_bytes``), so a crash of this process, SIGKILL
            included, leaves the last commit whole; its older files go once
            the new one is in. A step already committed is not written again."""
            step = int(model.num_timesteps)
            if step == self.committed:
                return
            self.fh.flush()
            os.fsync(self.fh.fileno())
            state = {
                "step": step,
                "episode": self.episode,
                "metrics_bytes": metrics.stat().st_size,
                "wall_time": wall + time.perf_counter() - t0,
                "model": f"model-{step}.zip",
                "replay": f"replay-{step}.pkl",
            }
            for name, write in (
                (state["model"], model.save),
                (state["replay"], model.save_replay_buffer),
            ):
                buf = io.BytesIO()
                write(buf)
                atomic_write_bytes(run / name, buf.getvalue())
            atomic_write_bytes(state_path, json.dumps(state).encode())
            self.committed = step
            drop_uncommitted(run, state)

        def _on_rollout_start(self) -> None:
            # SB3 calls this before each step (train_freq 1), once the last
            # step's transition is stored and its update done: the point where
            # a checkpoint holds exactly num_timesteps steps. (on_step comes
            # before both, and returning False from it drops them.)
            if model.num_timesteps % args.checkpoint_every == 0:
                self.save()
            if stop:
                raise Stop

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                if "episode" in info:
                    self.episode += 1
                    ep = info["episode"]
                    self.fh.write(
                        f"{model.num_timesteps},{self.episode},{float(ep['r'])},{int(ep['l'])}\n"
                    )
                    self.fh.flush()  # progress shows in metrics.csv as it happens
            return True

    cb = Save()
    stop: list[int] = []  # Ctrl-C or SIGTERM: learn() ends before the next step, saved there
    previous = {
        sig: signal.signal(sig, lambda signum, frame: stop.append(signum))
        for sig in (signal.SIGINT, signal.SIGTERM)
    }
    try:
        with contextlib.suppress(Stop):
            model.learn(args.frames - model.num_timesteps, callback=cb, reset_num_timesteps=False)
        cb.save()
    finally:
        cb.fh.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if stop:
        raise KeyboardInterrupt
    seconds = json.loads(state_path.read_text())["wall_time"]
    summary = {
        "learner": learner,
        "env_id": env_id(game),
        "seed": seed,
        "total_steps": int(model.num_timesteps),
        "wall_time_s": seconds,
        "episodes": cb.episode,
        "env_steps_per_s": model.num_timesteps / seconds,
    }
    atomic_write_bytes(run / "summary.json", (json.dumps(summary, indent=2) + "\n").encode())
    return time.perf_counter() - t0


# --- evaluation -----------------------------------------------------------------
#: Evaluation episodes are cut here: MinAtar's envs have no time limit, and a
#: greedy policy that stalls (a Seaquest sub that never dives) never ends.
EVAL_MAX_STEPS = 5_000


def evaluate_run(learner: str, game: str, run: Path, episodes: int) -> dict[str, Any]:
    """Greedy and sampled returns of the final policy, cached per step count."""
    cache = run / "bench_eval.json"
    step = steps_done(run)
    key = {"step": step, "episodes": episodes, "max_steps": EVAL_MAX_STEPS}
    if cache.is_file():
        cached = json.loads(cache.read_text())
        # Evaluations cached before the cap existed ran uncapped to the end: kept.
        if all(cached.get(k, v if k == "max_steps" else None) == v for k, v in key.items()):
            return dict(cached)
    out: dict[str, Any] = dict(key)
    if learner.startswith("sb3"):
        out.update(_evaluate_sb3(learner, game, run, episodes))
    else:
        from agents.evaluate import evaluate

        for mode in ("greedy", "sample"):
            result = evaluate(run, episodes, mode, seed=10_000, max_steps=EVAL_MAX_STEPS)
            out[mode], out[f"{mode}_cut"] = float(result["mean_return"]), result["cut_episodes"]
    atomic_write_bytes(cache, (json.dumps(out) + "\n").encode())
    return out


def _evaluate_sb3(learner: str, game: str, run: Path, episodes: int) -> dict[str, float]:
    import gymnasium as gym

    from agents.envs import make_task_env
    from saei.integrations.sb3 import evaluate_on_task
    from saei.sampling import Sampling

    task = gym.wrappers.TimeLimit(make_task_env(env_id(game)), EVAL_MAX_STEPS)
    committed = json.loads((run / "state.json").read_text())
    model = sb3_class(learner).load(run / committed["model"], device="cpu")
    out = {}
    if learner == "sb3-dqn":
        n_actions = gym.spaces.flatdim(task.action_space)  # Discrete(n): n
        for mode, eps in (("greedy", 0.0), ("sample", 0.1)):
            rng = np.random.default_rng(10_000)
            returns = []
            for k in range(episodes):
                obs, _ = task.reset(seed=10_000 + k)
                total, done = 0.0, False
                while not done:
                    if rng.random() < eps:
                        a = int(rng.integers(n_actions))
                    else:
                        a = int(model.predict(obs, deterministic=True)[0])
                    obs, r, term, trunc, _ = task.step(a)
                    total, done = total + float(r), term or trunc
                returns.append(total)
            out[mode] = float(np.mean(returns))
        return out
    modes: tuple[Sampling, ...] = ("greedy", "sample")
    for mode in modes:
        out[mode] = float(
            np.mean(evaluate_on_task(model, task, episodes, sampling=mode, seed=10_000))
        )
    return out


# --- aggregation ----------------------------------------------------------------
def read_curve(run: Path) -> tuple[np.ndarray, np.ndarray]:
    steps, returns = [], []
    path = run / "metrics.csv"
    if not path.is_file():
        return np.zeros(0), np.zeros(0)
    with open(path) as fh:
        for row in csv.DictReader(fh):
            steps.append(int(row["step"]))
            returns.append(float(row["return"]))
    return np.asarray(steps), np.asarray(returns)


def running_mean_at(steps: np.ndarray, returns: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Mean return of the last WINDOW episodes that ended at or before each grid frame."""
    out = np.full(len(grid), np.nan)
    csum = np.concatenate([[0.0], np.cumsum(returns)])
    for i, g in enumerate(grid):
        n = int(np.searchsorted(steps, g, side="right"))
        if n:
            lo = max(0, n - WINDOW)
            out[i] = (csum[n] - csum[lo]) / (n - lo)
    return out


def reached(run: Path) -> int:
    steps = steps_done(run)
    ckpt = run / "state.json"
    if ckpt.is_file():
        steps = max(steps, int(json.loads(ckpt.read_text())["step"]))
    s, _ = read_curve(run)
    return max(steps, int(s[-1]) if len(s) else 0)


def max_drop(curve: np.ndarray) -> float:
    """Largest fall of the running mean below its running peak (0 if it never falls)."""
    c = curve[~np.isnan(curve)]
    if len(c) == 0:
        return float("nan")
    return float(np.max(np.maximum.accumulate(c) - c))


def fmt(values: list[float]) -> str:
    v = [x for x in values if x is not None and not math.isnan(x)]
    if not v:
        return "n/a"
    return f"{np.mean(v):.2f} ± {np.std(v):.2f}" if len(v) > 1 else f"{v[0]:.2f}"


def aggregate(args: argparse.Namespace, timings: dict[str, float]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import EngFormatter

    rows: dict[tuple[str, str], dict[str, Any]] = {}
    fig, axes = plt.subplots(
        1, len(args.games), figsize=(4.2 * len(args.games), 3.6), squeeze=False
    )
    for ax, game in zip(axes[0], args.games, strict=True):
        present = {}
        for learner in args.learners:  # the equal budget is over the learners asked for
            dirs = [d for d in run_dirs(args.out, learner, game, list(range(10))) if reached(d)]
            if dirs:
                present[learner] = dirs
        if not present:
            ax.set_title(f"{game} (no runs)")
            continue
        budget = min(reached(d) for dirs in present.values() for d in dirs)
        grid = np.linspace(budget / 50, budget, 50)
        for learner, dirs in present.items():
            curves = np.stack([running_mean_at(*read_curve(d), grid) for d in dirs])
            finals = [float(c[-1]) for c in curves]
            evals = [
                evaluate_run(learner, game, d, args.eval_episodes)
                for d in dirs
                if steps_done(d) == reached(d)  # finished stages only
            ]
            rows[(game, learner)] = {
                "budget": budget,
                "seeds": len(dirs),
                "final": finals,
                "spread": float(np.std(finals)),
                "drop": [max_drop(c) for c in curves],
                "greedy": [e["greedy"] for e in evals],
                "sample": [e["sample"] for e in evals],
                "eval_steps": sorted({e["step"] for e in evals}),
                "cut": {m: sum(e.get(f"{m}_cut", 0) for e in evals) for m in ("greedy", "sample")},
            }
            mean, std = np.nanmean(curves, 0), np.nanstd(curves, 0)
            ax.plot(grid, mean, label=f"{LABELS[learner]} ({len(dirs)})")
            ax.fill_between(grid, mean - std, mean + std, alpha=0.2)
        ax.set_title(f"MinAtar/{game}-v1")
        ax.set_xlabel("frames")
        ax.xaxis.set_major_formatter(EngFormatter(sep=""))  # 300k, not 300000 (labels overlap)
    axes[0, 0].set_ylabel(f"training return (mean of last {WINDOW} episodes)")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    args.figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.figure, dpi=110)
    results = args.out / f"results-{args.figure.stem}.json"
    results.write_text(
        json.dumps({f"{g}/{lrn}": v for (g, lrn), v in rows.items()}, indent=1) + "\n"
    )
    print(report(rows, args, timings))
    print(f"figure -> {args.figure}; numbers -> {results}")


def claims(
    rows: dict[tuple[str, str], dict[str, Any]], full: int, learner: str = "psadpg"
) -> list[str]:
    """The paper's two Atari claims, judged for ``learner`` (a PSADPG variant) against DQN."""
    name = LABELS[learner]
    games = [g for g in GAMES if (g, learner) in rows and (g, "dqn") in rows]
    if not games:
        return [f"No game has both {name} and DQN runs yet: both claims unclear."]
    budget = min(rows[(g, learner)]["budget"] for g in games)
    at = "at this budget" if budget < full else "at the full budget"
    who = "" if learner == "psadpg" else f", judged for {name}"
    stable, near = [], []
    for g in games:
        p, d = rows[(g, learner)], rows[(g, "dqn")]
        stable.append((g, np.mean(p["drop"]), np.mean(d["drop"]), p["spread"], d["spread"]))
        near.append((g, np.mean(p["final"]), np.mean(d["final"]), np.std(d["final"])))
    n_more_stable = sum(pd < dd and ps <= ds for _, pd, dd, ps, ds in stable)
    n_less_stable = sum(pd > dd and ps > ds for _, pd, dd, ps, ds in stable)
    detail = "; ".join(
        f"{g}: drop {pd:.2f} vs {dd:.2f}, spread {ps:.2f} vs {ds:.2f}"
        for g, pd, dd, ps, ds in stable
    )
    if n_more_stable > len(games) / 2:
        verdict = "holds"
    elif n_less_stable > len(games) / 2:
        verdict = "fails"
    else:
        verdict = "unclear"
    lines = [
        f'- **"PSADPG performs more stable than DQN"**{who}: {verdict} {at} ({budget} frames '
        f"of {full}). {name} is more stable (smaller mean largest drop *and* no larger seed "
        f"spread) on {n_more_stable} of {len(games)} games, less stable on "
        f"{n_less_stable}. {name} vs DQN — {detail}."
    ]
    n_near = sum(p >= 0.8 * d or p >= d - s for _, p, d, s in near)
    detail = "; ".join(f"{g}: {p:.2f} vs {d:.2f} (± {s:.2f})" for g, p, d, s in near)
    verdict = "holds" if n_near > len(games) / 2 else "fails"
    lines.append(
        f'- **"PSADPG almost achieves the result of DQN"**{who} (read as: its mean final '
        f"return >= 80% of DQN's, or within one DQN seed std): {verdict} {at} "
        f"({budget} frames of {full}); it is on {n_near} of {len(games)} games. "
        f"Final training return, {name} vs DQN — {detail}."
    )
    return lines


def eval_note(row: dict[str, Any]) -> str:
    """The comment a table row gets when its evaluations are not of every seed at its budget.

    >>> eval_note({"budget": 100000, "seeds": 3, "greedy": [1.0, 2.0], "eval_steps": [500000]})
    ' <!-- evaluated at 500000; 2 of 3 seeds evaluated, the others mid-stage -->'
    >>> eval_note({"budget": 100000, "seeds": 3, "greedy": [1.0, 2.0, 3.0], "eval_steps": [100000]})
    ''
    """
    notes = []
    if row["eval_steps"] and row["eval_steps"] != [row["budget"]]:
        notes.append(f"evaluated at {','.join(map(str, row['eval_steps']))}")
    if len(row["greedy"]) < row["seeds"]:
        notes.append(
            f"{len(row['greedy'])} of {row['seeds']} seeds evaluated, the others mid-stage"
        )
    return f" <!-- {'; '.join(notes)} -->" if notes else ""


def report(
    rows: dict[tuple[str, str], dict[str, Any]], args: argparse.Namespace, timings: dict[str, float]
) -> str:
    out = [
        "| game | learner | seeds | frames (equal budget) | training return | "
        "greedy eval | sampled eval | spread over seeds | largest drop after peak |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for (game, learner), r in rows.items():
        out.append(
            f"| {game} | {LABELS[learner]} | {r['seeds']} | {r['budget']} | {fmt(r['final'])} "
            f"| {fmt(r['greedy'])} | {fmt(r['sample'])} | {r['spread']:.2f} "
            f"| {fmt(r['drop'])} |" + eval_note(r)
        )
    cut = [
        f"{g} {LABELS[lrn]} {m} {n}"
        for (g, lrn), r in rows.items()
        for m, n in r["cut"].items()
        if n
    ]
    if cut:
        out += ["", f"Evaluation episodes cut at {EVAL_MAX_STEPS} steps (the policy stalled, "
                f"{args.eval_episodes} per seed and mode): " + "; ".join(cut) + "."]  # fmt: skip
    variants = [lrn for lrn in ("psadpg", "psadpg-icl") if any(k[1] == lrn for k in rows)]
    for learner in variants or ["psadpg"]:
        out += ["", *claims(rows, args.full_budget, learner)]
    out.append("")
    if timings:
        out.append("Wall time of the parts run by the last invocation (2 shared CPU cores):")
        out += [f"- {k}: {v:.0f} s" for k, v in timings.items()]
    return "\n".join(out)


def record_timing(path: Path, part: str, seconds: float) -> None:
    """Append ``{part: seconds}`` to the JSON list at ``path``, replaced atomically
    (several invocations may share one ``--out``)."""
    with open(path.with_name(f"{path.name}.lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # parallel parts: one read-append-replace at a time
        old = json.loads(path.read_text()) if path.is_file() else []
        atomic_write_bytes(path, (json.dumps([*old, {part: seconds}], indent=1) + "\n").encode())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--games", nargs="+", default=list(GAMES), choices=GAMES)
    parser.add_argument("--learners", nargs="+", default=list(LEARNERS), choices=LEARNERS + PROBES)
    parser.add_argument("--seeds", type=int, nargs="+", help="override every learner's seeds")
    parser.add_argument("--frames", type=int, default=500_000)
    parser.add_argument("--full-budget", type=int, default=500_000, help="the claims' budget")
    parser.add_argument("--checkpoint-every", type=int, default=10_000)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument(
        "--compile",
        default="optimizer",
        choices=COMPILE_MODES,
        help="saei-train --compile for our learners (default optimizer: faster here)",
    )
    parser.add_argument("--out", type=Path, default=Path("runs/minatar"))
    parser.add_argument("--figure", type=Path, help="learning curves (default OUT/minatar.png)")
    parser.add_argument("--report-only", action="store_true")
    parser.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="parts run at once, each its own process (one per core; default 1)",
    )
    parser.add_argument("--no-report", action="store_true", help="train and evaluate only")
    args = parser.parse_args()
    if args.jobs < 1:
        parser.error(f"--jobs must be at least 1, got {args.jobs}")
    args.out.mkdir(parents=True, exist_ok=True)
    args.figure = args.figure or args.out / "minatar.png"
    # Started with SIGINT ignored (`cmd &` from a script), Python installs no
    # handler, and a --jobs child would train on through its parent's SIGINT.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _interrupt)
    import torch

    torch.set_num_threads(1)  # as saei-train's torch_threads: parts share the cores
    timings: dict[str, float] = {}
    failed: list[Part] = []
    parts = plan(args)
    left = [remaining_seconds(p, args) for p in parts]
    print(plan_line(left, args.frames, args.jobs), flush=True)
    if not args.report_only:
        if args.jobs > 1:
            path = args.out / "timings.json"
            before = len(json.loads(path.read_text())) if path.is_file() else 0
            failed = run_parallel(parts, args)
            for entry in json.loads(path.read_text())[before:] if path.is_file() else []:
                timings.update(entry)  # what the children recorded
        else:
            for part in parts:
                if (seconds := run_part(part, args)) is not None:
                    timings[part.timing_key(args.frames)] = seconds
    if not args.no_report:
        aggregate(args, timings)
    if failed:
        names = ", ".join(p.name() for p in failed)
        sys.exit(f"failed parts: {names} (their output: {args.out / 'logs'})")


if __name__ == "__main__":
    try:
        main()
    except KeyboardInterrupt:  # the parts have saved their checkpoints: say so, no traceback
        sys.exit(
            "learning_minatar: interrupted; every run saved its checkpoint, "
            "rerun the same command to resume"
        )
