"""``saei-plot DIR... [--out FILE] [--title T] [--band minmax|std|none]``: learning curves.

Plots ``mean_return_100`` (each run's running mean of the last 100 episode
returns, from its ``metrics.csv``) against env steps, as the paper's
Figures 3 and 4.

Grouping: runs are grouped by what they say they are, not by their folder
names: the algorithm (with the critic for PSADPG, double/dueling for DQN) and
the env id from ``summary.json``. A run without a readable ``summary.json``
(a run still going, or killed, writes it only at the end) falls back to a
folder named as ``saei-train`` names them, ``ALGO-ENV-seedS``, and joins the
one group of that algorithm and env if there is exactly one (the folder name
does not tell the critic); a run known neither way stands alone under its
folder name. Env ids match with ``/`` read as ``-``. Each group is one colour. A group of one
run is drawn as that run's curve; a group of several (seeds) is drawn as the
mean across runs of their curves, interpolated onto a common grid of 200
steps spanning the steps every run reached, with a shaded band across runs:
min-max by default (``--band std``: mean +-1 standard deviation across runs,
``--band none``: no band). The legend's title says which band is drawn.

``metrics.csv``: a last row cut short (the run was killed while writing it:
the file does not end with a newline) is skipped. Any other damage (a row
with the wrong number of fields, a value that is not a number, steps going
backwards as when two runs wrote into one file) is an error naming the file
and line. A run with no finished episode yet is left out with a note; it is an
error only if no run has one. A directory given twice is drawn once.

``--out`` (default ``learning_curves.png``):

- an existing directory: the figure is written into it as
  ``DIR/learning_curves.png``;
- a name without a suffix gets ``.png`` appended (``--out curves`` writes
  ``curves.png``); a suffix must name a format matplotlib writes (png, pdf,
  svg, ...);
- its directory must exist and be writable; the file is written to a
  temporary name beside it and renamed, so a failure leaves nothing behind and
  never half of an older figure.

The path actually written is printed. Bad input of any kind (a missing run,
a damaged file, an output path under a file or in a read-only location, an
unknown flag): one line ``saei-plot: error: ...`` on stderr, exit status 2,
nothing created.

Example:
    >>> import tempfile
    >>> d = Path(tempfile.mkdtemp())
    >>> _ = (d / "metrics.csv").write_text("step,mean_return_100\\n10,-5.0\\n20,-4.0\\n")
    >>> main([str(d), "--out", str(d / "curves")])  # doctest: +ELLIPSIS
    wrote .../curves.png: ... (1 run)
    0
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import math
import os
import sys
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, NoReturn, get_args

import numpy as np
from numpy.typing import NDArray

from agents.config import RUN_NAME

__all__ = [
    "DEFAULT_NAME",
    "Band",
    "PlotError",
    "Run",
    "group_curves",
    "group_runs",
    "load_run",
    "main",
    "plot_runs",
    "read_curve",
    "resolve_out",
    "run_label",
]

Band = Literal["minmax", "std", "none"]
BANDS: tuple[Band, ...] = get_args(Band)
BAND_TITLES = {
    "minmax": "shaded: min-max across seeds",
    "std": "shaded: mean \u00b1 1 std across seeds",
    "none": None,
}
DEFAULT_NAME = "learning_curves.png"
"""The file written when ``--out`` is omitted or names an existing directory."""
GRID_POINTS = 200

Curve = tuple[NDArray[np.float64], NDArray[np.float64]]


class PlotError(ValueError):
    """Bad input to ``saei-plot``; the message is one line naming the problem."""


def _reason(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    text = str(exc)
    return text.splitlines()[0] if text else type(exc).__name__


# --- reading runs -------------------------------------------------------------------------


def _read_metrics(run_dir: Path) -> tuple[Curve, bool]:
    """((steps, mean_return_100), whether a partial last row was skipped)."""
    path = run_dir / "metrics.csv"
    if not run_dir.exists():
        raise PlotError(f"no metrics.csv in {run_dir}: no such run directory")
    if not run_dir.is_dir():
        raise PlotError(f"no metrics.csv in {run_dir}: it is a file, not a run directory")
    if not path.is_file():
        raise PlotError(f"no metrics.csv in {run_dir}")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise PlotError(f"cannot read {path}: {_reason(exc)}") from None
    partial = bool(text) and not text.endswith("\n")
    if partial:  # killed mid-write: drop the unfinished last line
        text = text[: text.rfind("\n") + 1]
    rows = csv.reader(io.StringIO(text, newline=""))
    header = next(rows, None)
    if header is None:  # empty (killed before the header was flushed)
        return (np.empty(0), np.empty(0)), partial
    for column in ("step", "mean_return_100"):
        if column not in header:
            raise PlotError(f"{path} has no {column} column (header: {','.join(header)})")
    i_step, i_mean = header.index("step"), header.index("mean_return_100")
    steps: list[float] = []
    values: list[float] = []
    for row in rows:
        line = rows.line_num
        if len(row) != len(header):
            raise PlotError(
                f"{path} line {line}: {len(row)} fields where the header has {len(header)}"
            )
        if row[i_mean] == "":
            continue  # no episode in the window yet
        try:
            step, value = float(row[i_step]), float(row[i_mean])
        except ValueError:
            raise PlotError(
                f"{path} line {line}: step {row[i_step]!r} or mean_return_100 "
                f"{row[i_mean]!r} is not a number"
            ) from None
        if not math.isfinite(step) or (steps and step < steps[-1]):
            raise PlotError(
                f"{path} line {line}: step {row[i_step]} after {steps[-1] if steps else '-'} "
                "(two runs writing into one file?)"
            )
        steps.append(step)
        values.append(value)
    return (np.asarray(steps, dtype=np.float64), np.asarray(values, dtype=np.float64)), partial


def read_curve(run_dir: str | Path) -> Curve:
    """(steps, mean_return_100) of one run's ``metrics.csv``; a partial last row is skipped.

    Raises:
        PlotError: (a ValueError) no such run, no ``metrics.csv``, or a damaged one.

    Example:
        >>> import tempfile
        >>> d = Path(tempfile.mkdtemp())
        >>> _ = (d / "metrics.csv").write_text("step,mean_return_100\\n10,-5.0\\n20,-4.0\\n30,-3")
        >>> read_curve(d)[1].tolist()
        [-5.0, -4.0]
    """
    return _read_metrics(Path(run_dir))[0]


def _variant(algo: str, cfg: dict[str, Any] | None) -> str:
    """The algorithm's label; with ``cfg`` None (unknown settings), the bare algorithm."""
    if algo == "psadpg":
        return "PSADPG" if cfg is None else f"PSADPG ({cfg.get('critic', '?')} critic)"
    if algo == "dqn":
        extras = [x for x in ("double", "dueling") if cfg and cfg.get(x)]
        return "DQN" + (f" ({', '.join(extras)})" if extras else "")
    return algo


@dataclass(frozen=True, eq=False)
class Run:
    """One run directory as ``saei-plot`` reads it.

    Attributes:
        path: the directory.
        steps, values: its curve (env steps, ``mean_return_100``).
        algo, env_id, seed: from ``summary.json`` (or the folder name); None if unknown.
        label: the algorithm variant, e.g. ``PSADPG (concat critic)``; the
            folder name where the algorithm is unknown.
        partial_row: a cut-short last row of ``metrics.csv`` was skipped.
        note: why the metadata came from the folder name, if it did.
        from_summary: the metadata came from ``summary.json`` (else the
            folder name, which does not tell the critic or DQN variant).
    """

    path: Path
    steps: NDArray[np.float64]
    values: NDArray[np.float64]
    algo: str | None
    env_id: str | None
    seed: int | None
    label: str
    partial_row: bool = False
    note: str | None = None
    from_summary: bool = False

    @property
    def group(self) -> str:
        """The legend label of its group: variant and env id.

        Example:
            >>> Run(Path("r"), np.zeros(0), np.zeros(0), "dqn", "Acrobot-v1", 0, "DQN").group
            'DQN, Acrobot-v1'
        """
        return f"{self.label}, {self.env_id}" if self.env_id else self.label


def _metadata(run_dir: Path) -> tuple[str | None, str | None, int | None, str, str | None]:
    """(algo, env_id, seed, label, note) from summary.json, else from the folder name."""
    note = None
    summary = run_dir / "summary.json"
    if summary.is_file():
        try:
            data = json.loads(summary.read_text(encoding="utf-8"))
            if not isinstance(data, dict) or not isinstance(data.get("algo"), str):
                raise ValueError("no algo in it")
        except (OSError, ValueError) as exc:
            note = f"{summary} is unreadable ({_reason(exc)}); grouping {run_dir} by its name"
        else:
            cfg = data.get("config")
            cfg = cfg if isinstance(cfg, dict) else {}
            algo = data["algo"]
            env = data.get("env_id", cfg.get("env_id"))
            seed = data.get("seed", cfg.get("seed"))
            return (
                algo,
                env if isinstance(env, str) else None,
                seed if isinstance(seed, int) and not isinstance(seed, bool) else None,
                _variant(algo, cfg),
                None,
            )
    m = RUN_NAME.match(run_dir.resolve().name)
    if m:
        algo = m["algo"]
        return algo, m["env"], int(m["seed"]), _variant(algo, None), note
    return None, None, None, run_dir.resolve().name, note


def run_label(run_dir: str | Path) -> str:
    """Label of a run's algorithm variant: from its ``summary.json``, else its folder name.

    Example:
        >>> run_label("runs/some_run")
        'some_run'
        >>> run_label("runs/dqn-Acrobot-v1-seed3")
        'DQN'
    """
    return _metadata(Path(run_dir))[3]


def load_run(run_dir: str | Path) -> Run:
    """Read one run directory (curve and metadata).

    Raises:
        PlotError: as :func:`read_curve`.

    Example:
        >>> import tempfile
        >>> d = Path(tempfile.mkdtemp()) / "psadpg-Acrobot-v1-seed2"
        >>> d.mkdir()
        >>> _ = (d / "metrics.csv").write_text("step,mean_return_100\\n10,-5.0\\n")
        >>> r = load_run(d)
        >>> r.algo, r.env_id, r.seed, r.steps.tolist()
        ('psadpg', 'Acrobot-v1', 2, [10.0])
    """
    path = Path(run_dir)
    (steps, values), partial = _read_metrics(path)
    algo, env, seed, label, note = _metadata(path)
    known = (path / "summary.json").is_file() and note is None
    return Run(path, steps, values, algo, env, seed, label, partial, note, known)


def group_runs(runs: Iterable[Run]) -> dict[str, list[Run]]:
    """Runs with at least one episode, grouped by algorithm variant and env, in the order seen.

    Env ids compare with ``/`` read as ``-`` (a folder name cannot hold the
    ``/`` of ``ALE/Amidar-v5``). A run known only by its folder name (no
    ``summary.json`` yet: still training, or killed) joins the one group of
    the same algorithm and env if there is exactly one; else it forms its own.

    Example:
        >>> mk = lambda s: Run(Path(f"r{s}"), np.ones(1), np.ones(1), "dqn", "E", s, "DQN")
        >>> {k: len(v) for k, v in group_runs([mk(0), mk(1)]).items()}
        {'DQN, E': 2}
    """
    with_episodes = [r for r in runs if len(r.steps)]

    def env_key(r: Run) -> str:
        return (r.env_id or "").replace("/", "-")

    keys: dict[int, tuple[str, str]] = {}
    display: dict[tuple[str, str], str] = {}
    for i, r in enumerate(with_episodes):
        if r.from_summary or r.algo is None:
            keys[i] = (r.label, env_key(r))
            display.setdefault(keys[i], r.group)
    for i, r in enumerate(with_episodes):
        if i in keys:
            continue
        same = {
            keys[j]
            for j, o in enumerate(with_episodes)
            if j in keys and o.algo == r.algo and env_key(o) == env_key(r)
        }
        keys[i] = same.pop() if len(same) == 1 else (r.label, env_key(r))
        display.setdefault(keys[i], r.group)
    groups: dict[str, list[Run]] = {}
    for i, r in enumerate(with_episodes):
        groups.setdefault(display[keys[i]], []).append(r)
    return groups


def group_curves(
    curves: Sequence[Curve], points: int = GRID_POINTS
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(grid, curves on it stacked one row per run, mean across runs) over the common steps.

    The grid spans the steps every curve reached: from the latest first step
    to the earliest last one.

    Example:
        >>> a = (np.array([0.0, 10.0]), np.array([0.0, 10.0]))
        >>> b = (np.array([0.0, 20.0]), np.array([2.0, 22.0]))
        >>> grid, ys, mean = group_curves([a, b], points=3)
        >>> grid.tolist(), mean.tolist(), ys.min(axis=0).tolist()
        ([0.0, 5.0, 10.0], [1.0, 6.0, 11.0], [0.0, 5.0, 10.0])
    """
    lo = max(float(s[0]) for s, _ in curves)
    hi = min(float(s[-1]) for s, _ in curves)
    if hi < lo:
        raise PlotError(f"the runs share no steps: one ends at {hi:g}, another starts at {lo:g}")
    grid = np.linspace(lo, hi, points)
    ys = np.stack([np.interp(grid, s, v) for s, v in curves])
    return grid, ys, ys.mean(axis=0)


# --- the output path ------------------------------------------------------------------------


def _formats() -> dict[str, str]:
    try:
        from matplotlib.backend_bases import FigureCanvasBase
    except ImportError:
        raise PlotError("matplotlib is not installed (pip install 'saei[plot]')") from None
    return dict(FigureCanvasBase.get_supported_filetypes())


def _not_writable(d: Path) -> str | None:
    try:
        if os.statvfs(d).f_flag & os.ST_RDONLY:
            return "read-only file system"
    except OSError:
        pass
    if not os.access(d, os.W_OK | os.X_OK):
        return "permission denied"
    return None


def resolve_out(out: str | Path) -> Path:
    """The file ``saei-plot --out OUT`` writes; checks that it can be, creating nothing.

    An existing directory gets ``learning_curves.png`` inside it; a name without
    a suffix gets ``.png``.

    Raises:
        PlotError: an unknown format, a missing or unwritable directory, a path under a file.

    Example:
        >>> import tempfile
        >>> d = Path(tempfile.mkdtemp())
        >>> resolve_out(d) == d / "learning_curves.png", resolve_out(d / "c").name
        (True, 'c.png')
        >>> resolve_out(d / "c.xyz")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        agents.plot.PlotError: cannot write .../c.xyz: unknown format 'xyz' (use one of ...)
    """
    path = Path(out)
    if path.is_dir():
        path = path / DEFAULT_NAME
    elif not path.suffix:
        path = path.with_name(path.name + ".png")
    fmt = path.suffix[1:].lower()
    formats = _formats()
    if fmt not in formats:
        raise PlotError(
            f"cannot write {path}: unknown format {fmt!r} (use one of {', '.join(sorted(formats))})"
        )
    if path.is_dir():
        raise PlotError(f"cannot write {path}: it is a directory")
    parent = path.parent
    ancestor = parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise PlotError(f"cannot write {path}: {ancestor} is a file, not a directory")
    if ancestor != parent:
        raise PlotError(f"cannot write {path}: directory {parent} does not exist")
    why = _not_writable(parent)
    if why:
        raise PlotError(f"cannot write {path}: {parent} is not writable ({why})")
    return path


# --- drawing ---------------------------------------------------------------------------------


def _draw(groups: dict[str, list[Run]], out: Path, title: str | None, band: Band) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 4.5))
    ax = fig.add_subplot()
    banded = False
    for label, runs in groups.items():
        if len(runs) == 1:
            ax.plot(runs[0].steps, runs[0].values, label=label)
            continue
        seeds = [r.seed for r in runs]
        what = "seeds" if None not in seeds and len(set(seeds)) == len(seeds) else "runs"
        grid, ys, mean = group_curves([(r.steps, r.values) for r in runs])
        (line,) = ax.plot(grid, mean, label=f"{label}: mean of {len(runs)} {what}")
        if band == "minmax":
            lo, hi = ys.min(axis=0), ys.max(axis=0)
        elif band == "std":
            std = ys.std(axis=0)
            lo, hi = mean - std, mean + std
        else:
            continue
        ax.fill_between(grid, lo, hi, color=line.get_color(), alpha=0.2, linewidth=0)
        banded = True
    ax.set_xlabel("environment steps")
    ax.set_ylabel("mean return of the last 100 episodes")
    if title:
        ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(title=BAND_TITLES[band] if banded else None, fontsize="small")
    fig.tight_layout()
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    try:
        fig.savefig(tmp, dpi=120, format=out.suffix[1:].lower())
        os.replace(tmp, out)
    except OSError as exc:
        raise PlotError(f"cannot write {out}: {_reason(exc)}") from None
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def _load_all(run_dirs: Iterable[str | Path]) -> list[Run]:
    runs: list[Run] = []
    seen: set[str] = set()
    for d in run_dirs:
        key = os.path.realpath(d)
        if key not in seen:
            seen.add(key)
            runs.append(load_run(d))
    if not runs:
        raise PlotError("no run directories given")
    return runs


def plot_runs(
    run_dirs: Iterable[str | Path],
    out: str | Path,
    title: str | None = None,
    band: Band = "minmax",
) -> dict[str, int]:
    """Draw the grouped learning curves of ``run_dirs`` into ``out``; see the module docstring.

    ``out`` is resolved by :func:`resolve_out` (``learning_curves.png`` inside
    a directory, ``.png`` added to a name without a suffix). Returns the number
    of runs drawn in each group.

    Raises:
        PlotError: (a ValueError) bad runs, no finished episode in any, or an
            unwritable ``out``; nothing is written then.

    Example:
        >>> import tempfile
        >>> d = Path(tempfile.mkdtemp())
        >>> _ = (d / "metrics.csv").write_text("step,mean_return_100\\n10,-5.0\\n20,-4.0\\n")
        >>> list(plot_runs([d], d / "curves.png").values())
        [1]
    """
    if band not in BANDS:
        raise PlotError(f"unknown band {band!r}; expected one of {', '.join(BANDS)}")
    runs = _load_all(run_dirs)
    groups = group_runs(runs)
    if not groups:
        raise PlotError("no finished episodes in any of the runs")
    _draw(groups, resolve_out(out), title, band)
    return {k: len(v) for k, v in groups.items()}


# --- the command line ----------------------------------------------------------------------


class _UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise _UsageError(message)


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="saei-plot",
        description="Plot saei-train learning curves: one curve per algorithm and env, "
        "the mean across seeds with a band.",
    )
    parser.add_argument("dirs", nargs="+", type=Path, help="run directories")
    parser.add_argument(
        "--out",
        type=Path,
        default=Path(DEFAULT_NAME),
        help=f"output file (.png added without a suffix; {DEFAULT_NAME} inside a directory)",
    )
    parser.add_argument("--title", default=None)
    parser.add_argument(
        "--band",
        choices=BANDS,
        default="minmax",
        help="band across the seeds of a group: min-max (default), mean +-1 std, or none",
    )
    return parser


def main(argv: list[str] | None = None, *, note: Callable[[str], None] | None = None) -> int:
    """Entry point of ``saei-plot``; returns the exit status.

    Example:
        >>> main(["no/such/run"])  # prints one error line to stderr
        2
    """

    def say(message: str) -> None:
        print(f"saei-plot: note: {message}", file=sys.stderr)

    notes = note or say
    try:
        args = _parser().parse_args(argv)
    except _UsageError as exc:
        print(f"saei-plot: error: {exc}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help
        return exc.code if isinstance(exc.code, int) else 0
    try:
        runs = _load_all(args.dirs)
        for r in runs:
            if r.note:
                notes(r.note)
            if r.partial_row:
                notes(f"{r.path}/metrics.csv: skipped a partial last row")
            if not len(r.steps):
                notes(f"{r.path}: no finished episode yet; left out")
        groups = group_runs(runs)
        if not groups:
            raise PlotError("no finished episodes in any of the runs")
        out = resolve_out(args.out)
        _draw(groups, out, args.title, args.band)
    except PlotError as exc:
        print(f"saei-plot: error: {exc}", file=sys.stderr)
        return 2
    counts = ", ".join(f"{k} ({len(v)} run{'s' if len(v) > 1 else ''})" for k, v in groups.items())
    print(f"wrote {out}: {counts}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
