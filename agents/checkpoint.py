"""Checkpoints: one file per seed, written atomically, loadable on any device.

A checkpoint holds everything one seed's training needs to continue
bit-for-bit: its config, its slice of the networks and optimiser state, its
replay contents, every RNG, the env itself (pickled; Atari envs cannot be,
see :mod:`agents.loop`), the current observation and the loop's counters,
including the byte length of ``metrics.csv`` when it was written.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.metadata
import io
import os
import pickle
import platform
from pathlib import Path
from typing import Any

import numpy as np
import torch

from agents.config import CONFIGS, CommonConfig

CHECKPOINT_FORMAT = "saei-agents-checkpoint-v2"
#: What every checkpoint must hold; anything missing means a damaged file.
REQUIRED_KEYS = ("format", "algo", "config", "agent", "buffer", "writer", "env", "obs", "loop")
#: versions(): module -> its distribution, beyond python, torch and numpy.
VERSIONED_DISTRIBUTIONS = {
    "gymnasium": "gymnasium",
    "saei": "saei",
    "ale_py": "ale-py",
    "minatar": "minatar",
}


class CheckpointError(ValueError):
    """A checkpoint is missing, unreadable, damaged, or belongs to another algorithm."""


def versions() -> dict[str, str]:
    """Versions of the packages a result depends on (those installed).

    A module's own ``__version__`` where it has one (the code that ran, an
    editable checkout included), else its installed distribution's: MinAtar
    has no ``__version__``.

    Example:
        >>> {"python", "torch", "numpy", "gymnasium"} <= set(versions())
        True
    """
    out = {"python": platform.python_version(), "torch": torch.__version__, "numpy": np.__version__}
    for module, dist in VERSIONED_DISTRIBUTIONS.items():
        try:
            mod = importlib.import_module(module)
        except ImportError:
            continue
        try:
            out[module] = str(getattr(mod, "__version__", None) or importlib.metadata.version(dist))
        except importlib.metadata.PackageNotFoundError:
            out[module] = "unknown"
    return out


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that a reader sees the old file or the new one, never half.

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


def encode(ckpt: dict[str, Any]) -> bytes:
    """A checkpoint dict as the bytes :func:`load_checkpoint` reads back."""
    buf = io.BytesIO()
    torch.save({"format": CHECKPOINT_FORMAT, "versions": versions(), **ckpt}, buf)
    return buf.getvalue()


def load_checkpoint(path: Path, algo: str | None = None) -> dict[str, Any]:
    """Read and check a checkpoint (onto the CPU); ``algo`` (if given) must match.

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
    try:
        # Our own checkpoints hold NumPy arrays and a pickled env: trusted files only.
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # noqa: BLE001 - any failure to read means a bad file
        raise CheckpointError(
            f"cannot read checkpoint {path}: {type(exc).__name__}: {exc}"
        ) from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path} is not a saei-agents checkpoint ({CHECKPOINT_FORMAT})")
    missing = [key for key in REQUIRED_KEYS if key not in ckpt]
    if missing:
        raise CheckpointError(f"checkpoint {path} is damaged: no {', '.join(missing)}")
    if ckpt["algo"] not in CONFIGS:
        raise CheckpointError(f"checkpoint {path} names an unknown algorithm {ckpt['algo']!r}")
    if algo is not None and ckpt["algo"] != algo:
        raise CheckpointError(
            f"checkpoint {path} was written by {ckpt['algo']}, not {algo}; "
            f"resume it with 'saei-train {ckpt['algo']} --resume --out {path.parent}'"
        )
    ckpt["config"] = config_from_checkpoint(ckpt, path)
    return ckpt


def config_from_checkpoint(ckpt: dict[str, Any], path: Path | str = "checkpoint") -> CommonConfig:
    """The validated config a checkpoint was trained with.

    Raises:
        CheckpointError: unknown or missing settings, or values out of range.

    Example:
        >>> from agents.config import make_config
        >>> saved = dataclasses.asdict(make_config("dqn", lr=0.01))
        >>> config_from_checkpoint({"algo": "dqn", "config": saved}).lr
        0.01
        >>> config_from_checkpoint({"algo": "dqn", "config": {"lr": 0.01, "colour": 1}})
        Traceback (most recent call last):
        ...
        agents.checkpoint.CheckpointError: checkpoint checkpoint has unknown settings: colour
    """
    cls = CONFIGS[ckpt["algo"]]
    saved = ckpt["config"]
    if isinstance(saved, CommonConfig):
        return saved
    names = {f.name for f in dataclasses.fields(cls)}
    if not isinstance(saved, dict):
        raise CheckpointError(f"checkpoint {path} is damaged: config is not a mapping")
    unknown, missing = sorted(set(saved) - names), sorted(names - set(saved))
    if unknown:
        raise CheckpointError(f"checkpoint {path} has unknown settings: {', '.join(unknown)}")
    if missing:
        raise CheckpointError(f"checkpoint {path} lacks settings: {', '.join(missing)}")
    try:
        cfg = cls(**saved)
        cfg.validate()
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"checkpoint {path} has a bad config: {exc}") from None
    return cfg


def unpickle_env(ckpt: dict[str, Any], path: Path) -> Any:
    """The env saved in a checkpoint, or ``None`` if none was saved.

    Raises:
        CheckpointError: the saved env cannot be unpickled.
    """
    if ckpt["env"] is None:
        return None
    try:
        return pickle.loads(ckpt["env"])
    except Exception as exc:  # noqa: BLE001 - any failure to unpickle means a damaged file
        raise CheckpointError(
            f"checkpoint {path} is damaged: its env cannot be restored ({type(exc).__name__})"
        ) from None


__all__ = [
    "CHECKPOINT_FORMAT",
    "CheckpointError",
    "atomic_write_bytes",
    "config_from_checkpoint",
    "encode",
    "load_checkpoint",
    "unpickle_env",
    "versions",
]
