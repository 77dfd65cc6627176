"""``saei-train {psadpg,dqn} [--env ID] [--seed S | --seeds S ...] [--total-steps N] ...``

With no flags: PSADPG on Acrobot-v1 with the paper's settings for 200000 steps,
into ``runs/psadpg-Acrobot-v1-seed0`` (``metrics.csv``, ``summary.json``,
``checkpoint.pt`` and, with matplotlib, ``learning_curve.png``). Every
hyperparameter of :mod:`agents.config` is a flag (``--lr``, ``--critic``,
``--n-step``, ...). On Atari ids the Atari defaults of
:func:`agents.config.atari_overrides` apply unless a flag sets the value; on
MinAtar ids (``MinAtar/Breakout-v1``, ...) MinAtar's own DQN settings,
:func:`agents.config.minatar_overrides`.

``--seeds 0 1 2 3 4`` trains five independent agents in one process, batched
(see :mod:`agents.loop`), into one ordinary run directory per seed:
``runs/ALGO-ENV-seedS`` by default, ``DIR/ALGO-ENV-seedS`` with ``--out DIR``
(with ``--seed``, ``--out DIR`` is the run directory itself). The learning
curve of the seeds together goes to ``runs/ALGO-ENV.png`` (``DIR/...``).

``--resume`` continues the runs where their checkpoints left them, with the
checkpoints' settings (it takes ``--env``, ``--seed(s)`` and ``--out`` to find
them, and ``--total-steps`` to extend them, e.g. a finished 50000-step run to
500000); ``--overwrite`` replaces a run already in the directory (a run killed
before its first checkpoint cannot be resumed).

Exit status: 0 done, 2 bad input (one line on stderr, nothing created or
overwritten), 130/143 interrupted by SIGINT/SIGTERM (checkpoint saved;
continue with ``--resume``).
"""

from __future__ import annotations

import argparse
import dataclasses
import signal
import sys
from pathlib import Path
from typing import Any

from agents.checkpoint import CheckpointError
from agents.config import (
    ALGORITHMS,
    CRITICS,
    LOSSES,
    OPTIMIZERS,
    STORES,
    ConfigError,
    atari_overrides,
    config_fields,
    make_config,
    minatar_overrides,
    run_name,
)
from agents.envs import ActionSpaceError, EnvSpecError, is_atari, is_minatar
from agents.loop import COMPILE_MODES, DEVICES, DeviceError, Interrupted, Trainer
from agents.rundir import RunDirError

_CHOICES = {"critic": CRITICS, "store": STORES, "loss": LOSSES, "optimizer": OPTIMIZERS}
_SHORT = {"env_id": "--env"}
#: What bad input raises; anything else is a bug and keeps its traceback.
INPUT_ERRORS = (
    ConfigError,
    EnvSpecError,
    ActionSpaceError,
    CheckpointError,
    RunDirError,
    DeviceError,
)


def _flag(name: str) -> str:
    return _SHORT.get(name, "--" + name.replace("_", "-"))


def _bool(text: str) -> bool:
    low = text.lower()
    if low in ("1", "true", "yes", "on"):
        return True
    if low in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true/false, got {text!r}")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (one sub-command per algorithm, flags from the dataclasses).

    Example:
        >>> args = build_parser().parse_args(["dqn", "--double", "true", "--seeds", "0", "1"])
        >>> args.algo, args.double, args.seeds
        ('dqn', True, [0, 1])
    """
    parser = argparse.ArgumentParser(
        prog="saei-train", description="Train PSADPG or DQN (saei agents)."
    )
    sub = parser.add_subparsers(dest="algo", required=True, metavar="{psadpg,dqn}")
    for algo in ALGORITHMS:
        p = sub.add_parser(algo, help=f"train {algo}", argument_default=argparse.SUPPRESS)
        p.add_argument("--out", type=Path, help="run directory (--seed) or their parent (--seeds)")
        mode = p.add_mutually_exclusive_group()
        mode.add_argument("--resume", action="store_true", help="continue from the checkpoints")
        mode.add_argument("--overwrite", action="store_true", help="replace runs already there")
        p.add_argument("--no-progress", action="store_true", help="no progress bar")
        p.add_argument("--device", choices=DEVICES, help="default cpu; auto: CUDA if available")
        p.add_argument(
            "--compile",
            choices=COMPILE_MODES,
            help="torch.compile the optimiser steps or the whole update (default none)",
        )
        p.add_argument("--tensorboard", type=Path, help="also log to TensorBoard in this directory")
        defaults = make_config(algo)
        for f in config_fields(algo):
            default = getattr(defaults, f.name)
            kind: Any = _bool if isinstance(default, bool) else type(default)
            target = p if f.name != "seed" else p.add_mutually_exclusive_group()
            target.add_argument(
                _flag(f.name),
                dest=f.name,
                type=kind,
                choices=_CHOICES.get(f.name),
                metavar=None if f.name in _CHOICES else f.name.upper(),
                help=f"default {default}",
            )
            if f.name == "seed":
                target.add_argument(
                    "--seeds", type=int, nargs="+", metavar="S", help="several seeds, batched"
                )
    return parser


def default_out(algo: str, env_id: str, seed: int, parent: Path = Path("runs")) -> Path:
    """The run directory ``parent/ALGO-ENV-seedS`` (``/`` in ids becomes ``-``).

    Example:
        >>> default_out("psadpg", "ALE/Amidar-v5", 0).as_posix()
        'runs/psadpg-ALE-Amidar-v5-seed0'
    """
    return parent / run_name(algo, env_id, seed)


def run_dirs(algo: str, env_id: str, seeds: list[int], out: Path | None, many: bool) -> list[Path]:
    """Where each seed's run goes: ``--out`` itself for one ``--seed``, else one per seed.

    Example:
        >>> [p.as_posix() for p in run_dirs("dqn", "CartPole-v1", [0, 1], Path("x"), many=True)]
        ['x/dqn-CartPole-v1-seed0', 'x/dqn-CartPole-v1-seed1']
        >>> run_dirs("dqn", "CartPole-v1", [3], Path("x"), many=False)
        [PosixPath('x')]
    """
    if not many and out is not None:
        return [out]
    return [default_out(algo, env_id, s, out or Path("runs")) for s in seeds]


def write_learning_curve(dirs: list[Path], path: Path) -> Path | None:
    """Draw the runs in ``dirs`` into ``path`` (skipped without matplotlib or episodes).

    Example:
        >>> write_learning_curve([Path("no/such/run")], Path("x.png")) is None
        True
    """
    try:
        import matplotlib  # noqa: F401

        from agents.plot import PlotError, plot_runs
    except ImportError:
        return None
    try:
        plot_runs(dirs, path, title=path.stem)
    except PlotError:
        return None
    return path


def resolve_config(algo: str, given: dict[str, Any]) -> Any:
    """Paper defaults, then Atari / MinAtar defaults for those ids, then the flags given.

    Example:
        >>> resolve_config("psadpg", {"critic": "concat"}).critic
        'concat'
        >>> cfg = resolve_config("dqn", {"env_id": "MinAtar/Breakout-v1", "lr": 1e-3})
        >>> cfg.optimizer, cfg.hidden, cfg.lr
        ('rmsprop', 128, 0.001)
    """
    names = {f.name for f in dataclasses.fields(make_config(algo))}
    overrides = {k: v for k, v in given.items() if k in names}
    env_id = overrides.get("env_id", "Acrobot-v1")
    base: dict[str, Any] = (
        minatar_overrides() if is_minatar(env_id) else atari_overrides() if is_atari(env_id) else {}
    )
    return make_config(algo, **{**base, **overrides})


def _train(algo: str, args: dict[str, Any]) -> tuple[list[dict[str, Any]], list[Path]]:
    resume = bool(args.pop("resume", False))
    overwrite = bool(args.pop("overwrite", False))
    options = {
        "progress": not args.pop("no_progress", False),
        "device": args.pop("device", "cpu"),
        "compile": args.pop("compile", "none"),
        "tensorboard": args.pop("tensorboard", None),
    }
    out, many = args.pop("out", None), "seeds" in args
    seeds = args.pop("seeds") if many else [args.pop("seed", 0)]
    env_id = args.get("env_id", "Acrobot-v1")
    dirs = run_dirs(algo, env_id, seeds, out, many)
    cfg = None if resume else resolve_config(algo, {**args, "seed": seeds[0]})
    extend = args.get("total_steps") if resume else None
    trainer = Trainer(
        algo, cfg, dirs, None if resume else seeds, resume, overwrite, **options, total_steps=extend
    )
    ignored = [k for k in args if k not in ("env_id", "total_steps")] if resume else []
    if ignored:
        print(
            "saei-train: note: resuming with the checkpoints' settings; ignoring "
            + " ".join(_flag(k) for k in ignored),
            file=sys.stderr,
        )
    return trainer.run(), dirs


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``saei-train``; returns the exit status.

    Example:
        >>> main(["dqn", "--env", "NoSuchEnv-v0"])  # prints one error line to stderr
        2
    """
    args = vars(build_parser().parse_args(argv))
    algo = args.pop("algo")
    try:
        summaries, dirs = _train(algo, args)
    except INPUT_ERRORS as exc:
        print(f"saei-train: error: {exc}", file=sys.stderr)
        return 2
    except Interrupted as exc:
        for signum in (signal.SIGINT, signal.SIGTERM):  # a second one must not change the exit
            signal.signal(signum, signal.SIG_IGN)
        print(f"saei-train: {exc}; continue with the same command and --resume", file=sys.stderr)
        return 128 + exc.signum
    for d in dirs:
        write_learning_curve([d], d / "learning_curve.png")
    if len(dirs) > 1:
        s = summaries[0]
        combined = dirs[0].parent / f"{algo}-{s['env_id'].replace('/', '-')}.png"
        write_learning_curve(dirs, combined)
        print(f"learning curve of all seeds -> {combined}")
    for s, d in zip(summaries, dirs, strict=True):
        mean = s["final_mean_return_100"]
        print(
            f"{algo} {s['env_id']} seed {s['seed']}: {s['total_steps']} steps, "
            f"{s['episodes']} episodes, mean_return_100 "
            + ("n/a" if mean is None else f"{mean:.2f}")
            + f" -> {d}"
        )
    rate = summaries[0]["env_steps_per_s"]
    if rate is not None:
        print(f"{rate * len(dirs):.0f} env steps/s over {len(dirs)} seed(s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
