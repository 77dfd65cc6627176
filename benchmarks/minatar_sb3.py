"""One SB3 seed of the MinAtar benchmark, trained to ``--total-steps`` through SB3's checkpoints.

DQN trains on the raw env with our DQN's MinAtar settings (:func:`settings`); TD3, SAC, ...
through ``saei.SurrogateProbabilityEnv`` with ``OneHotReplayBuffer``, the same torso,
optimiser, replay, batch, learning start and gamma, SB3's defaults otherwise. The newest
model and replay are kept (``CheckpointCallback(save_replay_buffer=True)``) and loaded by the
next invocation; ``metrics.csv``, ``summary.json`` and ``eval_{greedy,sample}.json`` (on the
raw env, DQN sampling at MinAtar's final epsilon 0.1) are as ``saei-train`` / ``saei-eval``'s.

    python benchmarks/minatar_sb3.py TD3 --env MinAtar/Breakout-v1 --seed 0 \\
        --out runs/minatar/sb3-td3/sb3-td3-MinAtar-Breakout-v1-seed0 --total-steps 100000
"""

from __future__ import annotations

import argparse
import functools
import importlib
import json
import pickle
import re
import signal
import sys
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import stable_baselines3
import torch
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

import saei
from agents.config import RMSPROP_ALPHA, RMSPROP_CENTERED, RMSPROP_EPS, minatar_overrides
from agents.envs import make_task_env
from agents.evaluate import default_seed
from agents.loop import Interrupted
from agents.psadpg import NEAR_GREEDY
from agents.schedules import LinearSchedule
from saei.evaluation import EpisodePolicy, run_episodes
from saei.integrations.sb3 import OneHotReplayBuffer, deploy
from saei.integrations.sb3_simplex import SimplexEntropyTarget, SimplexFloorNoise
from saei.sampling import Sampling

PREFIX = "rl_model"  # CheckpointCallback's file names: PREFIX_STEP_steps.zip, ...
#: metrics.csv's columns; a surrogate learner's runs add two diagnostics of how it sampled.
COLUMNS = "step,episode,return,length"
DIAGNOSTICS = ",sampling_entropy,sampling_near_greedy_frac"


class MinAtarTorso(BaseFeaturesExtractor):
    """MinAtar's conv: 16 3x3 filters, stride 1, ReLU, flattened."""

    def __init__(self, space: gym.spaces.Box) -> None:
        c, h, w = space.shape
        super().__init__(space, 16 * (h - 2) * (w - 2))
        self.conv = torch.nn.Conv2d(c, 16, 3, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.conv(x.float())).flatten(1)


def epsilon_at(progress_remaining: float, frames: int) -> float:
    """MinAtar's epsilon at the frame SB3's ``progress_remaining`` stands for in ``learn()`` to
    ``frames`` (SB3's DQN sets its epsilon from it at every step, whatever the stage).

    >>> epsilon_at(1.0, 500_000), epsilon_at(0.5, 100_000), epsilon_at(0.0, 500_000)
    (1.0, 0.55, 0.1)
    """
    o = minatar_overrides()
    step = round((1.0 - progress_remaining) * frames)
    return LinearSchedule(o["eps_start"], o["eps_end"], o["eps_steps"])(step)


def settings(algo: str, seed: int) -> dict[str, Any]:
    """The constructor arguments of ``algo`` on MinAtar (see the module docstring)."""
    o = minatar_overrides()
    optimiser = {"alpha": RMSPROP_ALPHA, "eps": RMSPROP_EPS, "centered": RMSPROP_CENTERED}
    policy_kwargs = {"features_extractor_class": MinAtarTorso, "net_arch": [o["hidden"]]}
    policy_kwargs |= {"optimizer_class": torch.optim.RMSprop, "optimizer_kwargs": optimiser}
    out = {"learning_rate": o["lr"], "buffer_size": o["buffer_size"], "gamma": o["gamma"]}
    out |= {"batch_size": o["batch_size"], "learning_starts": o["learning_starts"], "seed": seed}
    out |= {"train_freq": 1, "gradient_steps": 1, "device": "cpu"}
    out["policy_kwargs"] = policy_kwargs | {"normalize_images": False}
    if algo == "DQN":  # its epsilon: set in train()
        return out | {"target_update_interval": o["target_update"], "max_grad_norm": 1e10}
    return out | {"replay_buffer_class": OneHotReplayBuffer}


def checkpoint_files(run: Path, step: int) -> tuple[Path, Path]:
    """The model and replay files of ``run``'s checkpoint at ``step``."""
    return run / f"{PREFIX}_{step}_steps.zip", run / f"{PREFIX}_replay_buffer_{step}_steps.pkl"


def saved_steps(run: Path) -> list[int]:
    """The steps at which ``run`` holds a model and a replay buffer, newest first."""
    names = [re.fullmatch(rf"{PREFIX}_(\d+)_steps\.zip", p.name) for p in run.glob("*.zip")]
    steps = [int(m[1]) for m in names if m and checkpoint_files(run, int(m[1]))[1].is_file()]
    return sorted(steps, reverse=True)


def prune(run: Path) -> None:
    """Remove all but the newest checkpoint (a replay pickle holds up to 100000 frames)."""
    for step in saved_steps(run)[1:]:
        for path in checkpoint_files(run, step):
            path.unlink()


class PrunedCheckpoints(CheckpointCallback):
    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            super()._on_step()
            prune(Path(self.save_path))
        return True


def resume(cls: Any, run: Path, env: gym.Env[Any, Any]) -> Any:
    """The newest checkpoint in ``run`` that loads, with its replay (the others removed)."""
    for step in saved_steps(run):
        model_file, replay_file = checkpoint_files(run, step)
        try:
            model = cls.load(model_file, env=env, device="cpu")
            model.load_replay_buffer(replay_file)
            return model
        except (EOFError, OSError, ValueError, pickle.UnpicklingError, zipfile.BadZipFile) as exc:
            print(f"{model_file}: cannot load ({exc}); removed", file=sys.stderr)
            model_file.unlink()
            replay_file.unlink()
    return None


class EpisodeLog(BaseCallback):
    """Appends a ``metrics.csv`` row per episode (from SB3's ``Monitor`` info); where the header
    has :data:`DIAGNOSTICS`, with the episode's mean entropy (nats) of the vectors the env
    sampled from (noise included, unlike PSADPG's ``policy_entropy`` of mu(s)) and the
    fraction of its steps whose largest probability exceeds ``NEAR_GREEDY``."""

    def __init__(self, path: Path, episodes: int) -> None:
        super().__init__()
        self.path, self.episodes = path, episodes
        with open(path) as f:
            self.diagnostics = f.readline().strip().endswith(DIAGNOSTICS)
        self.steps: dict[int, list[tuple[float, bool]]] = {}  # env -> (entropy, near greedy)

    def _on_step(self) -> bool:
        for i, info in enumerate(self.locals["infos"]):
            if self.diagnostics:
                p = np.asarray(info["action_probs"], dtype=np.float64)
                h = -float(np.sum(p * np.log(np.where(p > 0, p, 1.0))))
                self.steps.setdefault(i, []).append((h, bool(p.max() > NEAR_GREEDY)))
            if "episode" in info:
                self.episodes += 1
                ep = info["episode"]
                row = f"{self.num_timesteps},{self.episodes},{ep['r']},{ep['l']}"
                if self.diagnostics:
                    h, greedy = np.mean(self.steps.pop(i), axis=0)
                    row += f",{h},{greedy}"
                with open(self.path, "a") as f:
                    f.write(row + "\n")
        return True


class StopOnSignal(BaseCallback):
    """Ends ``learn()`` at the step in which SIGINT or SIGTERM came, so that the caller saves
    a whole checkpoint (SB3 has no such callback; an exception raised mid-step could leave a
    replay half written). SB3 stops before it stores and learns from that step, as at its
    CheckpointCallback's saves. Its handlers hold from ``with`` to its end; ``signum``: the
    first.

    >>> with StopOnSignal() as stop:
    ...     signal.raise_signal(signal.SIGTERM)
    ...     stop.signum, stop._on_step()
    (<Signals.SIGTERM: 15>, False)
    """

    def __init__(self) -> None:
        super().__init__()
        self.signum: signal.Signals | None = None
        self._previous: dict[int, Any] = {}

    def _catch(self, signum: int, frame: Any) -> None:
        self.signum = self.signum or signal.Signals(signum)

    def _on_step(self) -> bool:
        return self.signum is None

    def __enter__(self) -> StopOnSignal:
        self._previous = {s: signal.signal(s, self._catch) for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def __exit__(self, *exc: object) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)


def keep_rows_to(path: Path, step: int, header: str = COLUMNS) -> int:
    """Drop the rows of ``metrics.csv`` after ``step`` (trained again); how many are left. A new
    file gets ``header``, an existing one keeps its own.

    >>> import tempfile
    >>> path = Path(tempfile.mkdtemp()) / "metrics.csv"
    >>> _ = path.write_text("step,episode,return,length\\n90,1,2.0,90\\n150,2,0.0,60\\n16")
    >>> keep_rows_to(path, 100), path.read_text()
    (1, 'step,episode,return,length\\n90,1,2.0,90\\n')
    """
    if not path.is_file():
        path.write_text(header + "\n")
        return 0
    header, *rows = path.read_text().splitlines(keepends=True)
    kept = [row for row in rows if row.endswith("\n") and int(row.split(",")[0]) <= step]
    path.write_text(header + "".join(kept))
    return len(kept)


def run_config(args: argparse.Namespace) -> dict[str, Any]:
    """What the run is beyond its algorithm, for ``summary.json`` (and ``saei-plot``'s labels):
    the policy class, the simplex flags set, and the constructor arguments, ``policy_kwargs``'
    flattened in.

    >>> args = argparse.Namespace(policy="m:SimplexTD3Policy", simplex_floor=True,
    ...     simplex_entropy_target=False, kwargs={"policy_kwargs": {"ent_coef": 0.15}, "tau": 0.01})
    >>> run_config(args)
    {'policy': 'SimplexTD3Policy', 'simplex_floor': True, 'tau': 0.01, 'ent_coef': 0.15}
    """
    out: dict[str, Any] = {"policy": args.policy.rpartition(":")[2]}
    out |= {k: True for k in ("simplex_floor", "simplex_entropy_target") if getattr(args, k)}
    kwargs = dict(args.kwargs)
    policy_kwargs = kwargs.pop("policy_kwargs", None) or {}
    return out | kwargs | policy_kwargs


def train(args: argparse.Namespace) -> Any:
    """Train (or resume) to ``args.total_steps``; the model.

    Raises:
        Interrupted: SIGINT or SIGTERM came; the model and replay were saved at its step.
    """
    cls = getattr(stable_baselines3, args.algo)
    task = make_task_env(args.env)
    env = task if args.algo == "DQN" else saei.SurrogateProbabilityEnv(task)
    args.out.mkdir(parents=True, exist_ok=True)
    model = resume(cls, args.out, env)
    if model is None:
        module, _, name = args.policy.rpartition(":")
        policy = getattr(importlib.import_module(module), name) if module else name
        extra = dict(args.kwargs)
        if args.simplex_floor:
            o = minatar_overrides()
            schedule = o["eps_start"], o["eps_end"], o["eps_steps"]
            extra["action_noise"] = SimplexFloorNoise(env.action_space, *schedule)
        base = settings(args.algo, args.seed)  # a variant's policy_kwargs add to the torso's
        extra["policy_kwargs"] = base["policy_kwargs"] | (extra.get("policy_kwargs") or {})
        model = cls(policy, env, **(base | extra))
    if args.algo == "DQN":  # MinAtar's schedule by frames, whatever the stage
        model.exploration_schedule = functools.partial(epsilon_at, frames=args.total_steps)
    header = COLUMNS if args.algo == "DQN" else COLUMNS + DIAGNOSTICS
    episodes = keep_rows_to(args.out / "metrics.csv", model.num_timesteps, header)
    if model.num_timesteps < args.total_steps:
        log = EpisodeLog(args.out / "metrics.csv", episodes)
        saves = PrunedCheckpoints(args.checkpoint_every, str(args.out), save_replay_buffer=True)
        with StopOnSignal() as stop:
            # the entropy target first: a checkpoint at a step holds that step's coefficient
            callbacks: list[BaseCallback] = (
                [SimplexEntropyTarget()] if args.simplex_entropy_target else []
            )
            callbacks += [saves, log, stop]
            model.learn(
                args.total_steps - model.num_timesteps,
                callback=CallbackList(callbacks),
                reset_num_timesteps=False,
            )
        model_file, replay_file = checkpoint_files(args.out, model.num_timesteps)
        model.save(model_file)
        model.save_replay_buffer(replay_file)
        prune(args.out)
        if stop.signum is not None:
            raise Interrupted(stop.signum, model.num_timesteps, [model_file, replay_file])
        summary = {"algo": args.algo, "env_id": args.env, "seed": args.seed}
        summary |= {"config": run_config(args), "total_steps": model.num_timesteps}
        summary |= {"episodes": log.episodes}
        (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return model


def policy(model: Any, algo: str, mode: Sampling, seed: int) -> EpisodePolicy:
    """``model`` acting on the raw task env, greedy or sampled (see the module docstring)."""
    if algo != "DQN":
        deployed = deploy(model, sampling=mode, seed=seed)
        return lambda obs, info: deployed(obs, info.get("action_mask"))
    rng = np.random.default_rng(seed)
    eps = 0.0 if mode == "greedy" else minatar_overrides()["eps_end"]
    n = int(model.action_space.n)

    def act(obs: Any, info: dict[str, Any]) -> int:
        explore = rng.random() < eps
        return int(rng.integers(n)) if explore else int(model.predict(obs, deterministic=True)[0])

    return act


def evaluate(model: Any, args: argparse.Namespace) -> None:
    """``eval_greedy.json`` and ``eval_sample.json`` of the trained model, seeded as saei-eval's."""
    task, seed = make_task_env(args.env), default_seed(args.seed, args.eval_episodes)
    modes: tuple[Sampling, ...] = ("greedy", "sample")
    for mode in modes:
        act = policy(model, args.algo, mode, seed)
        played = run_episodes(task, act, args.eval_episodes, seed=seed, max_steps=args.max_steps)
        result = {"algo": args.algo, "env_id": args.env, "mode": mode, "seed": seed}
        result |= {"episodes": args.eval_episodes, "trained_steps": model.num_timesteps}
        result |= {"mean_return": float(np.mean(played.returns))}
        result |= {"std_return": float(np.std(played.returns)), "max_steps": args.max_steps}
        result |= {"cut_episodes": played.cut, "returns": played.returns}
        (args.out / f"eval_{mode}.json").write_text(json.dumps(result, indent=2) + "\n")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("algo", choices=("DQN", "TD3", "SAC", "DDPG"), help="DQN: on the raw env")
    parser.add_argument("--env", required=True, help="a MinAtar id, e.g. MinAtar/Breakout-v1")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True, help="the run directory")
    parser.add_argument("--total-steps", type=int, required=True)
    parser.add_argument("--checkpoint-every", type=int, default=10_000)
    parser.add_argument("--policy", default="MlpPolicy", help="SB3's name, or MODULE:CLASS")
    parser.add_argument("--kwargs", type=json.loads, default={}, help="constructor arguments")
    parser.add_argument("--simplex-floor", action="store_true", help="TD3/DDPG: the floor noise")
    parser.add_argument(
        "--simplex-entropy-target",
        action="store_true",
        help='TD3/DDPG: learn SimplexTD3Policy\'s ent_coef "auto" (SimplexEntropyTarget)',
    )
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--max-steps", type=int, default=5_000, help="evaluation episodes' cap")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)  # as saei-train: parts share the cores
    try:
        evaluate(train(args), args)
    except KeyboardInterrupt:  # outside learn(), where StopOnSignal's handlers do not hold
        sys.exit(f"minatar_sb3: interrupted; {args.out} resumes from its last checkpoint")
    except Interrupted as exc:
        print(f"minatar_sb3: {exc}; the same command resumes from there", file=sys.stderr)
        sys.exit(128 + exc.signum)


if __name__ == "__main__":
    main()
