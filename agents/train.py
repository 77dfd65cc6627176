"""``saei-train ALGO [--env ID] [--seed S | --seeds S ...] [--total-steps N] ...``

``ALGO`` is a name of :data:`agents.config.REGISTRY`. Every config field is a flag (``--lr``,
``--n-step``, ...); Atari and MinAtar ids get their own defaults unless a flag sets the value.
With no flags: PSADPG on Acrobot-v1 for 200000 steps into ``runs/psadpg-Acrobot-v1-seed0``
(``metrics.csv``, ``summary.json``, ``checkpoint.pt``, ``learning_curve.png`` with matplotlib).

``--seeds 0 1 2`` trains the seeds batched in one process (:mod:`agents.loop`), each into
``runs/ALGO-ENV-seedS`` (``DIR/ALGO-ENV-seedS`` with ``--out DIR``; with ``--seed``, ``--out``
is the run directory), and draws them together into ``runs/ALGO-ENV.png``. ``--resume``
continues with the checkpoints' settings (``--total-steps`` extends them), ``--overwrite``
replaces a run, ``--tensorboard DIR`` also logs to ``DIR/<run name>``.

Exit status: 0 done, 2 bad input (one line on stderr, nothing created or overwritten), 130/143
interrupted by SIGINT/SIGTERM (checkpoint saved; a Ctrl-C before training starts: one line, 130).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import signal
import sys
from pathlib import Path
from typing import Any, NoReturn

from agents.checkpoint import CheckpointError
from agents.config import (
    REGISTRY,
    ConfigError,
    atari_overrides,
    check_seeds,
    literal_choices,
    make_config,
    minatar_overrides,
    run_name,
)
from agents.envs import ActionSpaceError, EnvSpecError, ObservationSpaceError, is_atari, is_minatar
from agents.loop import COMPILE_MODES, DEVICES, DeviceError, Interrupted, Trainer
from agents.plot import PlotError, plot_runs
from agents.rundir import RunDirError, os_error_reason, unwritable_reason

#: What bad input raises; anything else is a bug and keeps its traceback.
INPUT_ERRORS: tuple[type[Exception], ...] = (ConfigError, EnvSpecError, ActionSpaceError)
INPUT_ERRORS += (ObservationSpaceError, CheckpointError, RunDirError, DeviceError)


def _flag(name: str) -> str:
    return "--env" if name == "env_id" else "--" + name.replace("_", "-")


def _bool(text: str) -> bool:
    """``--double true`` (argparse's ``BooleanOptionalAction`` takes only ``--no-double``)."""
    if text.lower() in ("1", "true", "yes", "on", "0", "false", "no", "off"):
        return text.lower() in ("1", "true", "yes", "on")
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
        auto = "default auto: the whole update as one graph on long runs"
        p.add_argument("--compile", choices=COMPILE_MODES, help=f"torch.compile; {auto}")
        p.add_argument("--tensorboard", type=_path, help="also log to TensorBoard here")
        defaults, choices = make_config(algo), literal_choices(REGISTRY[algo].config)
        for f in dataclasses.fields(defaults):
            default = getattr(defaults, f.name)
            switch = isinstance(default, bool)  # --twin-critics alone means true
            target = p if f.name != "seed" else p.add_mutually_exclusive_group()
            target.add_argument(
                _flag(f.name),
                dest=f.name,
                type=_bool if switch else type(default),
                nargs="?" if switch else None,
                const=True if switch else None,
                choices=choices.get(f.name),
                metavar="BOOL" if switch else None if f.name in choices else f.name.upper(),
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


def _write_learning_curve(dirs: list[Path], path: Path) -> bool:
    """Draw the runs in ``dirs`` into ``path``; False if not drawn (no matplotlib, no episode)."""
    try:
        plot_runs(dirs, path, title=path.stem)
    except PlotError:
        return False
    return True


def check_tensorboard(path: Path) -> None:
    """Refuse ``--tensorboard DIR`` (no TensorBoard, ``DIR`` not creatable) before any run starts.

    Creates nothing. Below a directory that does not exist yet the OS says only "no such file",
    so each name to be created is held to its file system's ``NAME_MAX``.

    Example:
        >>> check_tensorboard(Path("no/such/" + "x" * 300))
        Traceback (most recent call last):
        ...
        agents.config.ConfigError: --tensorboard no/such/xx...x: a name in it is too long: ...
    """
    try:
        import torch.utils.tensorboard  # noqa: F401
    except ImportError as exc:
        raise ConfigError(
            f'--tensorboard needs TensorBoard: pip install -e ".[tensorboard]" ({exc})'
        ) from None
    missing, where = [], path.absolute()
    try:
        while not os.path.lexists(where):
            missing.append(where.name)
            where = where.parent
        name_max = os.pathconf(where, "PC_NAME_MAX")
        if not where.is_dir():
            why: str | None = f"{where} is a file, not a directory"
        elif any(len(os.fsencode(name)) > name_max for name in missing):
            why = f"a name in it is too long: longer than the {name_max} bytes of its file system"
        else:
            why = unwritable_reason(where)
    except OSError as exc:  # a name too long, a loop of links, ...
        why = os_error_reason(exc)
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
    names = {f.name for f in dataclasses.fields(REGISTRY[algo].config)}
    overrides = {k: v for k, v in given.items() if k in names}
    env_id = overrides.get("env_id", "Acrobot-v1")
    base: dict[str, Any] = (
        minatar_overrides() if is_minatar(env_id) else atari_overrides() if is_atari(env_id) else {}
    )
    return make_config(algo, **{**base, **overrides})


def _prepare(algo: str, args: dict[str, Any]) -> tuple[Trainer, list[Path]]:
    """Check the flags, then build the trainer (claiming its run directories)."""
    resume, overwrite = args.pop("resume", False), args.pop("overwrite", False)
    progress = not args.pop("no_progress", False)
    options = {"progress": progress, "compile": args.pop("compile", "auto")}
    options |= {name: args.pop(name) for name in ("device", "tensorboard") if name in args}
    out, many = args.pop("out", None), "seeds" in args
    seeds = args.pop("seeds") if many else [args.pop("seed", 0)]
    check_seeds(seeds)
    env_id = args.get("env_id", "Acrobot-v1")
    if out is not None and not many:
        dirs = [out]
    else:
        dirs = [default_out(algo, env_id, s, out or Path("runs")) for s in seeds]
    cfg = None if resume else resolve_config(algo, {**args, "seed": seeds[0]})
    if "tensorboard" in options:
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
        _write_learning_curve([d], d / "learning_curve.png")
    combined = dirs[0].parent / f"{algo}-{summaries[0]['env_id'].replace('/', '-')}.png"
    if len(dirs) > 1 and _write_learning_curve(dirs, combined):
        print(f"learning curve of all seeds -> {combined}")
    for s, d in zip(summaries, dirs, strict=True):
        mean = "n/a" if s["final_mean_return_100"] is None else f"{s['final_mean_return_100']:.2f}"
        steps = f"{s['total_steps']} steps, {s['episodes']} episodes"
        print(f"{algo} {s['env_id']} seed {s['seed']}: {steps}, mean_return_100 {mean} -> {d}")
    rate = summaries[0]["env_steps_per_s"]
    if rate is not None:
        print(f"{rate * len(dirs):.0f} env steps/s over {len(dirs)} seed(s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
