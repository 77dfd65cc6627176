"""Checkpoints: one file per seed, written atomically, loadable on any device.

A checkpoint holds all one seed needs to continue bit for bit: config, networks and
optimiser state, replay, every RNG, the pickled env (not Atari's), the observation and
the loop's counters, with the length of ``metrics.csv`` when it was written.
:func:`save_batch` writes every seed's to ``checkpoint.pt.new``, then renames each over
``checkpoint.pt``: a complete set of new files is the commit point, so :func:`load_batch`
finishes a save that a crash interrupted after it and discards one interrupted before.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.metadata
import io
import os
import pickle
import platform
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium.vector import SyncVectorEnv

from agents.base import Agent
from agents.config import REGISTRY, CommonConfig
from agents.envs import vectorize
from agents.progress import LoopState
from agents.replay import FrameReplayBuffer, NStepWriter, SeedReplay
from agents.rundir import os_error_reason

__all__ = ["CHECKPOINT", "CHECKPOINT_FORMAT", "PENDING", "CheckpointError", "atomic_write_bytes"]
__all__ += ["load_batch", "load_checkpoint", "restore", "save_batch", "seed_checkpoint"]
__all__ += ["versions", "write_run_file"]

CHECKPOINT_FORMAT = "saei-agents-checkpoint-v2"
#: A seed's checkpoint in its run directory, and its next one until the batch commits it.
CHECKPOINT, PENDING = "checkpoint.pt", "checkpoint.pt.new"
#: What every checkpoint must hold; anything missing means a damaged file.
REQUIRED_KEYS = ("format", "algo", "config", "agent", "buffer", "writer", "env", "obs", "loop")
#: versions(): the modules beyond python, torch and numpy (distribution: ``_`` as ``-``).
VERSIONED = ("gymnasium", "saei", "ale_py", "minatar")


class CheckpointError(ValueError):
    """A checkpoint is missing, unreadable, damaged, another algorithm's, or cannot be written."""


def versions() -> dict[str, str]:
    """Versions of the packages a result depends on: ``__version__`` if imported, else installed.

    Example:
        >>> {"python", "torch", "numpy", "gymnasium"} <= set(versions())
        True
    """
    out = {"python": platform.python_version(), "torch": torch.__version__, "numpy": np.__version__}
    for module in VERSIONED:
        version = getattr(sys.modules.get(module), "__version__", None)
        with contextlib.suppress(importlib.metadata.PackageNotFoundError):
            out[module] = str(version or importlib.metadata.version(module.replace("_", "-")))
    return out


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that a reader sees the old file or the new one, never half.

    The data and the rename are both fsynced (it survives a power cut too).

    Example:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as d:
        ...     atomic_write_bytes(Path(d) / "x", b"abc")
        ...     (Path(d) / "x").read_bytes()
        b'abc'
    """
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def write_run_file(path: Path, data: bytes) -> None:
    """:func:`atomic_write_bytes`, a failure to write being a one-line :class:`CheckpointError`.

    Example:
        >>> write_run_file(Path("/no/such/dir/summary.json"), b"{}")
        Traceback (most recent call last):
        ...
        agents.checkpoint.CheckpointError: cannot write /no/such/dir/summary.json: no such file ...
    """
    try:
        atomic_write_bytes(path, data)
    except OSError as exc:
        raise CheckpointError(f"cannot write {path}: {os_error_reason(exc)}") from None


def load_checkpoint(path: Path, algo: str | None = None) -> dict[str, Any]:
    """Read and check a checkpoint (onto the CPU), its config validated; ``algo`` must match.

    Raises:
        CheckpointError: missing, unreadable, not ours, damaged (a required key
            missing or a config that does not fit), or from another algorithm.

    Example:
        >>> load_checkpoint(Path("no/such/dir/checkpoint.pt"))
        Traceback (most recent call last):
        ...
        agents.checkpoint.CheckpointError: no checkpoint at no/such/dir/checkpoint.pt
    """
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}")
    try:  # our own checkpoints hold NumPy arrays and a pickled env: trusted files only
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # noqa: BLE001 - any failure to read means a bad file
        raise CheckpointError(
            f"cannot read checkpoint {path}: {type(exc).__name__}: {exc}"
        ) from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path} is not a saei-agents checkpoint ({CHECKPOINT_FORMAT})")
    if missing := [key for key in REQUIRED_KEYS if key not in ckpt]:
        raise CheckpointError(f"checkpoint {path} is damaged: no {', '.join(missing)}")
    if ckpt["algo"] not in REGISTRY:
        raise CheckpointError(f"checkpoint {path} names an unknown algorithm {ckpt['algo']!r}")
    if algo is not None and ckpt["algo"] != algo:
        raise CheckpointError(
            f"checkpoint {path} was written by {ckpt['algo']}, not {algo}; "
            f"resume it with 'saei-train {ckpt['algo']} --resume --out {path.parent}'"
        )
    cls, saved = REGISTRY[ckpt["algo"]].config, ckpt["config"]
    if not isinstance(saved, dict):
        raise CheckpointError(f"checkpoint {path} is damaged: config is not a mapping")
    names = {f.name for f in dataclasses.fields(cls)}
    if unknown := sorted(set(saved) - names):
        raise CheckpointError(f"checkpoint {path} has unknown settings: {', '.join(unknown)}")
    if missing := sorted(names - set(saved)):
        raise CheckpointError(f"checkpoint {path} lacks settings: {', '.join(missing)}")
    try:
        ckpt["config"] = cls(**saved)
        ckpt["config"].validate()
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"checkpoint {path} has a bad config: {exc}") from None
    return ckpt


def seed_checkpoint(
    algo: str,
    cfg: CommonConfig,
    agent: Agent,
    replay: SeedReplay,
    k: int,
    env: Any,
    obs: np.ndarray,
    loop: dict[str, Any],
) -> bytes:
    """Seed ``k``'s checkpoint file: ``cfg`` its own config, ``env`` its env (``None``: unsaved)."""
    try:
        env_state = None if env is None else pickle.dumps(env)
    except Exception:  # noqa: BLE001 - an env that does not pickle: resume starts a new episode
        env_state = None
    writer = replay.writers[k]
    ckpt = {
        "format": CHECKPOINT_FORMAT,
        "versions": versions(),
        "algo": algo,
        "config": dataclasses.asdict(cfg),
        "agent": agent.state_dict(k),
        "buffer": replay.buffers[k].state_dict(),
        "writer": writer.state_dict() if isinstance(writer, NStepWriter) else None,
        "env": env_state,
        "obs": np.array(obs),
        "loop": loop,
    }
    buf = io.BytesIO()
    torch.save(ckpt, buf)
    return buf.getvalue()


def save_batch(outs: Sequence[Path], blob: Callable[[int], bytes]) -> None:
    """Save ``blob(k)`` as the checkpoint of run directory ``outs[k]``, all committing together.

    Raises:
        CheckpointError: a file cannot be written; the message names it and the reason.
    """
    try:
        for k, out in enumerate(outs):
            atomic_write_bytes(out / PENDING, blob(k))
    except OSError as exc:
        _discard(outs)
        raise CheckpointError(
            f"cannot save checkpoint {out / PENDING}: {os_error_reason(exc)}; "
            f"the checkpoints before it stay, --resume continues from them"
        ) from None
    _commit(outs)


def _commit(outs: Sequence[Path]) -> None:
    for out in outs:
        try:
            os.replace(out / PENDING, out / CHECKPOINT)
            _fsync_dir(out)
        except OSError as exc:
            raise CheckpointError(
                f"cannot commit checkpoint {out / CHECKPOINT}: {os_error_reason(exc)}; "
                f"the new checkpoints are complete, --resume commits them"
            ) from None


def _discard(outs: Sequence[Path]) -> None:
    for out in outs:
        for name in (PENDING, PENDING + ".tmp"):
            with contextlib.suppress(OSError):
                (out / name).unlink(missing_ok=True)


def load_batch(outs: Sequence[Path], algo: str) -> list[dict[str, Any]]:
    """The checkpoints of a batch's run directories (:func:`load_checkpoint`), to resume.

    A save that a crash interrupted is first completed or undone (see the module docstring).

    Raises:
        CheckpointError: a checkpoint or ``metrics.csv`` is missing or damaged, or the seeds
            were trained apart (to different steps or with different settings).
    """
    if pending := [out for out in outs if (out / PENDING).is_file()]:
        new = {load_checkpoint(out / PENDING)["loop"]["step"] for out in pending}
        done = {
            load_checkpoint(out / CHECKPOINT)["loop"]["step"] for out in outs if out not in pending
        }
        (_commit if len(new) == 1 and done <= new else _discard)(pending)
    ckpts = [load_checkpoint(out / CHECKPOINT, algo) for out in outs]
    for out, ck in zip(outs, ckpts, strict=True):
        metrics = out / "metrics.csv"
        if not metrics.is_file():
            raise CheckpointError(f"{metrics} is missing; cannot resume")
        if metrics.stat().st_size < ck["loop"]["metrics_bytes"]:
            raise CheckpointError(f"{metrics} is shorter than the checkpoint records")
    if len(steps := sorted({ck["loop"]["step"] for ck in ckpts})) > 1:
        raise CheckpointError(
            f"the checkpoints are at different steps {steps}; resume each on its own"
        )
    first = dataclasses.replace(ckpts[0]["config"], seed=0)
    for out, ck in zip(outs, ckpts, strict=True):
        if dataclasses.replace(ck["config"], seed=0) != first:
            raise CheckpointError(
                f"{out} was trained with other settings than {outs[0]}; resume it on its own"
            )
    return ckpts


def restore(
    ckpts: Sequence[dict[str, Any]],
    outs: Sequence[Path],
    agent: Agent,
    replay: SeedReplay,
    envs: SyncVectorEnv,
    settings: dict[str, Any],
) -> tuple[LoopState, SyncVectorEnv, np.ndarray]:
    """Put a batch's checkpoints back into its agent, replay and envs: (state, envs, obs).

    Envs saved without their state (Atari's) start new episodes, seeded from
    the step, and their unfinished episodes are dropped from the replay.

    Raises:
        CheckpointError: a checkpoint does not fit the agent built from its config.
    """
    try:
        agent.load_state_dicts([ck["agent"] for ck in ckpts])
        for ck, buffer, writer in zip(ckpts, replay.buffers, replay.writers, strict=True):
            buffer.load_state_dict(ck["buffer"])
            if isinstance(writer, NStepWriter) and ck["writer"] is not None:
                writer.load_state_dict(ck["writer"])
        state = LoopState.restored([ck["loop"] for ck in ckpts], settings)
    except (KeyError, RuntimeError, ValueError, TypeError) as exc:
        raise CheckpointError(
            f"checkpoint {outs[0]} does not fit its own config: {exc!r}"
        ) from None
    saved: list[Any] = []
    for ck, out in zip(ckpts, outs, strict=True):
        try:
            saved.append(None if ck["env"] is None else pickle.loads(ck["env"]))
        except Exception as exc:  # noqa: BLE001 - any failure to unpickle means a damaged file
            raise CheckpointError(
                f"checkpoint {out} is damaged: its env cannot be restored ({type(exc).__name__})"
            ) from None
    if all(env is not None for env in saved):
        envs.close()
        return state, vectorize(saved), np.stack([ck["obs"] for ck in ckpts])
    for buffer, writer in zip(replay.buffers, replay.writers, strict=True):
        if isinstance(buffer, FrameReplayBuffer):
            buffer.abandon_episode()
        elif isinstance(writer, NStepWriter):
            writer.pending.clear()
    obs, _ = envs.reset(seed=[s + 1_000_003 * (state.step + 1) for s in agent.seeds])
    return state, envs, obs
