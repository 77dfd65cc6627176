"""``saei-train {psadpg,dqn} [--env ID] [--total-steps N] [--seed S] [--out DIR] [--resume] ...``

With no flags: PSADPG on Acrobot-v1 with the paper's settings for 200000 steps,
into ``runs/psadpg-Acrobot-v1-seed0`` (``metrics.csv``, ``summary.json``,
``checkpoint.pt`` and, with matplotlib, ``learning_curve.png``). Every hyperparameter of
:mod:`agents.config` is a flag (``--lr``, ``--critic``, ``--n-step``, ...). On
Atari ids the Atari defaults of :func:`agents.config.atari_overrides` apply
unless a flag sets the value. Exit status: 0 done, 2 bad input (one line on
stderr, nothing written), 130/143 interrupted by SIGINT/SIGTERM (checkpoint
saved; continue with ``--resume``).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any

from agents.config import (
    ALGORITHMS,
    CRITICS,
    LOSSES,
    STORES,
    atari_overrides,
    config_fields,
    make_config,
)
from agents.envs import ActionSpaceError, EnvSpecError, is_atari
from agents.loop import CheckpointError, Interrupted, RunExistsError, Trainer

_CHOICES = {"critic": CRITICS, "store": STORES, "loss": LOSSES}
_SHORT = {"env_id": "--env"}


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
        >>> args = build_parser().parse_args(["dqn", "--double", "true", "--env", "CartPole-v1"])
        >>> args.algo, args.double, args.env_id
        ('dqn', True, 'CartPole-v1')
    """
    parser = argparse.ArgumentParser(
        prog="saei-train", description="Train PSADPG or DQN (saei agents)."
    )
    sub = parser.add_subparsers(dest="algo", required=True, metavar="{psadpg,dqn}")
    for algo in ALGORITHMS:
        p = sub.add_parser(algo, help=f"train {algo}", argument_default=argparse.SUPPRESS)
        p.add_argument("--out", type=Path, help="run directory (default runs/ALGO_ENV_seedS)")
        p.add_argument("--resume", action="store_true", help="continue from DIR/checkpoint.pt")
        p.add_argument("--no-progress", action="store_true", help="no progress bar")
        defaults = make_config(algo)
        for f in config_fields(algo):
            default = getattr(defaults, f.name)
            kind: Any = _bool if isinstance(default, bool) else type(default)
            p.add_argument(
                _flag(f.name),
                dest=f.name,
                type=kind,
                choices=_CHOICES.get(f.name),
                metavar=None if f.name in _CHOICES else f.name.upper(),
                help=f"default {default}",
            )
    return parser


def default_out(algo: str, env_id: str, seed: int) -> Path:
    """The default run directory ``runs/ALGO-ENV-seedS`` (``/`` in ids becomes ``-``).

    Example:
        >>> default_out("psadpg", "ALE/Amidar-v5", 0).as_posix()
        'runs/psadpg-ALE-Amidar-v5-seed0'
    """
    return Path("runs") / f"{algo}-{env_id.replace('/', '-')}-seed{seed}"


def write_learning_curve(out: Path) -> Path | None:
    """Draw ``out/learning_curve.png`` (needs matplotlib; skipped without it or without episodes).

    Example:
        >>> write_learning_curve(Path("no/such/run")) is None
        True
    """
    try:
        import matplotlib  # noqa: F401

        from agents.plot import plot_runs
    except ImportError:
        return None
    path = out / "learning_curve.png"
    try:
        plot_runs([out], path, title=out.name)
    except (FileNotFoundError, ValueError):
        return None
    return path


def resolve_config(algo: str, given: dict[str, Any]) -> Any:
    """Paper defaults, then Atari defaults for Atari ids, then the flags given.

    Example:
        >>> resolve_config("psadpg", {"critic": "concat"}).critic
        'concat'
    """
    names = {f.name for f in dataclasses.fields(make_config(algo))}
    overrides = {k: v for k, v in given.items() if k in names}
    env_id = overrides.get("env_id", "Acrobot-v1")
    base: dict[str, Any] = atari_overrides() if is_atari(env_id) else {}
    return make_config(algo, **{**base, **overrides})


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``saei-train``; returns the exit status.

    Example:
        >>> main(["dqn", "--env", "NoSuchEnv-v0"])  # prints one error line to stderr
        2
    """
    args = vars(build_parser().parse_args(argv))
    algo = args.pop("algo")
    resume = bool(args.pop("resume", False))
    progress = not args.pop("no_progress", False)
    out = args.pop("out", None)
    try:
        cfg = None
        if not resume:
            cfg = resolve_config(algo, args)
        elif args:
            print(
                "saei-train: note: resuming with the checkpoint's settings; ignoring "
                + " ".join(_flag(k) for k in args),
                file=sys.stderr,
            )
        if out is None:
            if cfg is None:
                raise CheckpointError("--resume needs --out DIR")
            out = default_out(algo, cfg.env_id, cfg.seed)
        trainer = Trainer(algo, cfg, out, resume=resume, progress=progress)
        summary = trainer.run()
        curve = write_learning_curve(out)
    except (
        EnvSpecError,
        ActionSpaceError,
        CheckpointError,
        RunExistsError,
        ValueError,
        TypeError,
    ) as exc:
        print(f"saei-train: error: {exc}", file=sys.stderr)
        return 2
    except Interrupted as exc:
        print(
            f"saei-train: {exc}; continue with: saei-train {algo} --resume --out {out}",
            file=sys.stderr,
        )
        return 128 + exc.signum
    mean = summary["final_mean_return_100"]
    mean_text = "n/a" if mean is None else f"{mean:.2f}"
    rate = summary["env_steps_per_s"]
    rate_text = "n/a" if rate is None else f"{rate:.0f}"
    print(
        f"{algo} {summary['env_id']} seed {summary['seed']}: {summary['total_steps']} steps, "
        f"{summary['episodes']} episodes, mean_return_100 {mean_text}, "
        f"{rate_text} env steps/s -> {out}" + (f" ({curve.name})" if curve else "")
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
