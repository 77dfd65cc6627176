"""``saei-train ALGO [--env ID] [--seed S | --seeds S ...] [--total-steps N] ...``

``ALGO`` is one of :data:`agents.config.REGISTRY` (``psadpg``, ``dqn``).

With no flags: PSADPG on Acrobot-v1 with the paper's settings for 200000 steps,
into ``runs/psadpg-Acrobot-v1-seed0`` (``metrics.csv``, ``summary.json``,
``checkpoint.pt`` and, with matplotlib, ``learning_curve.png``). Every field of
:mod:`agents.config` is a flag (``--lr``, ``--n-step``, ...); on Atari and
MinAtar ids their own defaults apply unless a flag sets the value.

``--seeds 0 1 2 3 4`` trains five agents in one process, batched (see
:mod:`agents.loop`), into ``runs/ALGO-ENV-seedS`` each (``DIR/ALGO-ENV-seedS``
with ``--out DIR``; with ``--seed``, ``--out DIR`` is the run directory itself;
an empty ``--out`` is refused: say ``--out .``). The seeds' learning curve
together goes to ``runs/ALGO-ENV.png`` where matplotlib is installed.
``--tensorboard DIR`` also logs to ``DIR/<run name>``; it is refused before any
run directory is touched if TensorBoard is missing or ``DIR`` cannot be created.

``--resume`` continues the runs with their checkpoints' settings (``--env``,
``--seed(s)`` and ``--out`` find them, ``--total-steps`` extends them);
``--overwrite`` replaces a run already in the directory.

Exit status: 0 done, 2 bad input (one line on stderr, nothing created or
overwritten), 130/143 interrupted by SIGINT/SIGTERM (checkpoint saved; a
Ctrl-C before training starts also ends with one line and 130).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import signal
import stat
import sys
from pathlib import Path
from typing import Any, NoReturn

from agents.checkpoint import CheckpointError
from agents.config import (
    CRITICS,
    LOSSES,
    OPTIMIZERS,
    REGISTRY,
    STORES,
    ConfigError,
    atari_overrides,
    check_seeds,
    config_fields,
    make_config,
    minatar_overrides,
    run_name,
)
from agents.envs import (
    ActionSpaceError,
    EnvSpecError,
    ObservationSpaceError,
    is_atari,
    is_minatar,
)
from agents.loop import (
    AUTO_COMPILE_UPDATES,
    COMPILE_MODES,
    DEVICES,
    DeviceError,
    Interrupted,
    Trainer,
)
from agents.rundir import RunDirError, os_error_reason, unwritable_reason

_CHOICES = {"critic": CRITICS, "store": STORES, "loss": LOSSES, "optimizer": OPTIMIZERS}
_SHORT = {"env_id": "--env"}
#: What bad input raises; anything else is a bug and keeps its traceback.
INPUT_ERRORS = (
    ConfigError,
    EnvSpecError,
    ActionSpaceError,
    ObservationSpaceError,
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


def _path(text: str) -> Path:
    if not text:
        raise argparse.ArgumentTypeError("expected a directory, got '' ('.' is the current one)")
    return Path(text)


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line (argparse's own start with the usage)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (one sub-command per algorithm, flags from the dataclasses).

    Example:
        >>> args = build_parser().parse_args(["dqn", "--double", "true", "--seeds", "0", "1"])
        >>> args.algo, args.double, args.seeds
        ('dqn', True, [0, 1])
        >>> args = build_parser().parse_args(["psadpg", "--twin-critics", "--ent-coef", "auto"])
        >>> args.twin_critics, args.ent_coef
        (True, 'auto')
    """
    parser = _Parser(prog="saei-train", description="Train a saei agent.")
    sub = parser.add_subparsers(dest="algo", required=True)
    for algo in REGISTRY:
        p = sub.add_parser(algo, help=f"train {algo}", argument_default=argparse.SUPPRESS)
        p.add_argument("--out", type=_path, help="run directory (--seed) or their parent (--seeds)")
        mode = p.add_mutually_exclusive_group()
        mode.add_argument("--resume", action="store_true", help="continue from the checkpoints")
        mode.add_argument("--overwrite", action="store_true", help="replace runs already there")
        p.add_argument("--no-progress", action="store_true", help="no progress bar")
        p.add_argument("--device", choices=DEVICES, help="default cpu; auto: CUDA if available")
        p.add_argument(
            "--compile",
            choices=COMPILE_MODES,
            help="torch.compile the whole update as one graph or the optimiser steps; "
            f"default auto: the update, for runs of {AUTO_COMPILE_UPDATES} updates or more",
        )
        p.add_argument(
            "--tensorboard", type=_path, help="also log to TensorBoard in this directory"
        )
        defaults = make_config(algo)
        for f in config_fields(algo):
            default = getattr(defaults, f.name)
            switch = isinstance(default, bool)  # --twin-critics alone means true
            target = p if f.name != "seed" else p.add_mutually_exclusive_group()
            target.add_argument(
                _flag(f.name),
                dest=f.name,
                type=_bool if switch else type(default),
                nargs="?" if switch else None,
                const=True if switch else None,
                choices=_CHOICES.get(f.name),
                metavar="BOOL" if switch else None if f.name in _CHOICES else f.name.upper(),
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


def _stat(path: Path) -> os.stat_result | None:
    try:
        return path.stat()
    except FileNotFoundError:
        return None


def _uncreatable(path: Path) -> str | None:
    """Why the directory ``path`` could not be created and written to, or None; creates nothing.

    Each name to be created is held to its file system's ``NAME_MAX`` (below a
    directory that does not exist yet, ``stat`` says only "no such file").
    """
    missing, where = [], path.absolute()
    try:
        while (st := _stat(where)) is None:
            missing.append(where.name)
            where = where.parent
        name_max = os.pathconf(where, "PC_NAME_MAX")
    except OSError as exc:  # a name too long, a file in the way, a loop of links, ...
        return os_error_reason(exc)
    if not stat.S_ISDIR(st.st_mode):
        return f"{where} is a file, not a directory"
    if any(len(os.fsencode(name)) > name_max for name in missing):
        return f"a name in it is longer than the {name_max} bytes its file system allows"
    return unwritable_reason(where)


def check_tensorboard(path: Path) -> None:
    """Refuse ``--tensorboard DIR`` (no TensorBoard, ``DIR`` not creatable) before any run starts.

    Raises:
        ConfigError: one line naming what is wrong.

    Example:
        >>> check_tensorboard(Path("no/such/" + "x" * 300))
        Traceback (most recent call last):
        ...
        agents.config.ConfigError: --tensorboard no/such/xx...x: a name in it is longer than ...
    """
    try:
        import torch.utils.tensorboard  # noqa: F401
    except ImportError as exc:
        raise ConfigError(
            f'--tensorboard needs TensorBoard: pip install -e ".[tensorboard]" ({exc})'
        ) from None
    why = _uncreatable(path)
    if why is not None:
        raise ConfigError(f"--tensorboard {path}: {why}")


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


def _prepare(algo: str, args: dict[str, Any]) -> tuple[Trainer, list[Path]]:
    """Check the flags, then build the trainer (claiming its run directories)."""
    resume = bool(args.pop("resume", False))
    overwrite = bool(args.pop("overwrite", False))
    options = {
        "progress": not args.pop("no_progress", False),
        "device": args.pop("device", "cpu"),
        "compile": args.pop("compile", "auto"),
        "tensorboard": args.pop("tensorboard", None),
    }
    out, many = args.pop("out", None), "seeds" in args
    seeds = args.pop("seeds") if many else [args.pop("seed", 0)]
    check_seeds(seeds)
    env_id = args.get("env_id", "Acrobot-v1")
    dirs = run_dirs(algo, env_id, seeds, out, many)
    cfg = None if resume else resolve_config(algo, {**args, "seed": seeds[0]})
    if options["tensorboard"] is not None:
        check_tensorboard(options["tensorboard"])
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
    return trainer, dirs


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``saei-train``; returns the exit status.

    Example:
        >>> main(["dqn", "--env", "NoSuchEnv-v0"])  # prints one error line to stderr
        2
    """
    args = vars(build_parser().parse_args(argv))
    algo = args.pop("algo")
    try:
        try:
            trainer, dirs = _prepare(algo, args)
        except KeyboardInterrupt:  # a Ctrl-C before the loop's own handler is in place
            print("saei-train: interrupted by signal 2 before training started", file=sys.stderr)
            return 128 + signal.SIGINT
        summaries = trainer.run()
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
        if write_learning_curve(dirs, combined) is not None:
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
