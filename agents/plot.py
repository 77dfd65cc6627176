"""``saei-plot DIR... [--out FILE] [--metric NAME] [--title T] [--band minmax|std|none]
[--labels L...]``.

Draws against env steps the mean of the last 100 episodes' ``--metric`` (a column of each
run's ``metrics.csv``, default ``return`` as in the paper's Figures 3 and 4; empty cells left
out). Runs are grouped by algorithm variant and env id as ``summary.json`` says; a run without
one yet is known by its folder name (:data:`agents.config.RUN_NAME`) and joins the one group of
its algorithm and env, if there is exactly one. A group of several runs is drawn as their mean
on a grid of 200 steps that every run reached, with a band across them. ``--labels`` names the
groups in the legend instead, one label per group in the order their first runs are given
(for runs whose summary does not record what tells them apart; a group of several runs reads
``LABEL: mean of N seeds``). Bad input: one line
``saei-plot: error: ...`` on stderr, exit status 2, nothing created.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import textwrap
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any, Literal, NamedTuple, NoReturn, get_args

import numpy as np
from numpy.typing import NDArray

from agents.config import REGISTRY, RUN_NAME
from agents.metrics import MetricsError, read_curve, running_mean
from agents.rundir import os_error_reason, unwritable_reason

__all__ = ["DEFAULT_NAME", "PlotError", "Run", "load_run", "main", "plot_runs", "resolve_out"]

Band = Literal["minmax", "std", "none"]
BANDS: tuple[Band, ...] = get_args(Band)
BAND_TITLES = {"minmax": "min-max", "std": "mean \u00b1 1 std"}
DEFAULT_NAME = "learning_curves.png"
GRID_POINTS = 200
#: Characters per line of a legend entry and of the title: wider would be cut at the edges.
LEGEND_WIDTH, TITLE_WIDTH = 100, 70
WINDOW = 100
#: Settings named in a run's label where they differ from the default (PSADPG's critic always).
VARIANT_KEYS = ("store", "twin_critics", "ent_coef", "target_entropy_ratio", "double", "dueling")


class PlotError(ValueError):
    """Bad input to ``saei-plot``; the message is one line naming the problem."""


class Run(NamedTuple):
    """One run: the running mean of its metric, and what it is (None where unknown)."""

    steps: NDArray[np.float64]
    values: NDArray[np.float64]
    algo: str | None
    env_id: str | None
    seed: int | None
    label: str  # e.g. "PSADPG (concat critic), Acrobot-v1"; else the folder name
    from_summary: bool  # else from the folder name, which does not tell the variant


def _variant(algo: str, cfg: dict[str, Any]) -> str:
    if algo not in REGISTRY:  # e.g. an SB3 run of benchmarks/minatar_sb3.py: all it records
        shown = [(k, v) for k, v in cfg.items() if v not in (False, None, "MlpPolicy")]
        parts = [v if k == "policy" else k if v is True else f"{k} {v}" for k, v in shown]
        return algo + (f" ({', '.join(map(str, parts))})" if parts else "")
    default = REGISTRY[algo].config()
    parts = [f"{cfg['critic']} critic"] if "critic" in cfg else []
    for k in (k for k in VARIANT_KEYS if k in cfg and cfg[k] != getattr(default, k, None)):
        parts.append(k if cfg[k] is True else f"{k} {cfg[k]}")
    return algo.upper() + (f" ({', '.join(parts)})" if parts else "")


def load_run(
    run_dir: str | Path, metric: str = "return", note: Callable[[str], None] = lambda m: None
) -> Run:
    """Read ``metric`` from a run's ``metrics.csv``, and what the run is from ``summary.json``.

    ``note`` is called with what the reader noticed (a row skipped, no episode yet, ...).

    Example:
        >>> import tempfile
        >>> d = Path(tempfile.mkdtemp()) / "psadpg-Acrobot-v1-seed2"
        >>> d.mkdir()
        >>> _ = (d / "metrics.csv").write_text("step,return\\n10,-5.0\\n20,-4.0\\n")
        >>> r = load_run(d)
        >>> r.values.tolist(), r.algo, r.env_id, r.seed, r.label
        ([-5.0, -4.5], 'psadpg', 'Acrobot-v1', 2, 'PSADPG, Acrobot-v1')
    """
    path = Path(run_dir)
    try:
        curve = read_curve(path)
    except MetricsError as exc:
        raise PlotError(str(exc)) from None
    if curve.columns and metric not in curve.columns:
        have = ", ".join(curve.columns)
        raise PlotError(f"{path / 'metrics.csv'} has no column {metric!r}; it has: {have}")
    if curve.partial:
        note(f"{path / 'metrics.csv'}: skipped a partial last row")
    values = curve.columns.get(metric, np.zeros(0))
    kept = ~np.isnan(values)
    if not kept.any():
        note(f"{path}: no finished episode yet; left out")
    drawn = curve.steps[kept], running_mean(values[kept], WINDOW)
    try:
        data = json.loads((path / "summary.json").read_text(encoding="utf-8"))
        algo, env, seed = data["algo"], data.get("env_id"), data.get("seed")
        if not isinstance(algo, str):
            raise TypeError(algo)
    except FileNotFoundError:
        pass
    except (OSError, ValueError, LookupError, TypeError):
        note(f"{path / 'summary.json'} is unreadable; grouping {path} by its name")
    else:
        label = _variant(algo, data.get("config") or {}) + (f", {env}" if env else "")
        return Run(*drawn, algo, env, seed, label, True)
    if m := RUN_NAME.match(name := path.resolve().name):
        algo, env, seed = m["algo"], m["env"], int(m["seed"])
        return Run(*drawn, algo, env, seed, f"{algo.upper()}, {env}", False)
    return Run(*drawn, None, None, None, name, False)


def resolve_out(out: str | Path) -> Path:
    """The file that ``--out OUT`` names, checked to be writable (creates nothing).

    ``OUT/learning_curves.png`` for a directory, ``OUT.png`` for a name without a suffix, else
    ``OUT`` itself, in a format matplotlib writes.

    Example:
        >>> import tempfile
        >>> d = Path(tempfile.mkdtemp())
        >>> resolve_out(d) == d / DEFAULT_NAME, resolve_out(d / "c").name
        (True, 'c.png')
    """
    try:
        from matplotlib.backend_bases import FigureCanvasBase
    except ImportError:
        raise PlotError("matplotlib is not installed (pip install 'saei[plot]')") from None
    formats = FigureCanvasBase.get_supported_filetypes()
    path, why = Path(out), None
    try:
        if path.is_dir():
            path = path / DEFAULT_NAME
        elif not path.suffix:
            path = path.with_name(path.name + ".png")
        if path.suffix[1:].lower() not in formats:
            why = f"unknown format {path.suffix[1:]!r} (use one of {', '.join(sorted(formats))})"
        elif path.is_dir():
            why = "it is a directory"
        elif path.parent.is_file():
            why = f"{path.parent}: not a directory"
        elif parent := unwritable_reason(path.parent):
            why = f"{path.parent}: {parent}"
    except OSError as exc:
        why = os_error_reason(exc)
    if why:
        raise PlotError(f"cannot write {path}: {why}")
    return path


def _shown(text: str, width: int) -> str:
    """``text`` wrapped to ``width``, its ``$`` literal (matplotlib reads ``$...$`` as maths)."""
    return textwrap.fill(text, width).replace("$", r"\$")


def _draw(groups: dict[str, list[Run]], band: str, metric: str, title: str | None) -> Any:
    """The figure: one curve per group, a group of several runs as their mean and band."""
    from matplotlib.figure import Figure

    # the legend below the axes: long run labels would cover the curves inside them
    fig = Figure(figsize=(7, 4.5 + 0.3 * len(groups)), layout="constrained")
    ax, legend = fig.add_subplot(), None
    for label, members in groups.items():
        if len(members) == 1:
            ax.plot(members[0].steps, members[0].values, label=_shown(label, LEGEND_WIDTH))
            continue
        lo, hi = max(r.steps[0] for r in members), min(r.steps[-1] for r in members)
        if hi < lo:
            raise PlotError(
                f"the runs of {label} share no steps: one ends at {hi:g}, one starts at {lo:g}"
            )
        grid = np.linspace(lo, hi, GRID_POINTS)
        ys = np.stack([np.interp(grid, r.steps, r.values) for r in members])
        mean, std = ys.mean(0), ys.std(0)
        what = "seeds" if len({r.seed for r in members} - {None}) == len(members) else "runs"
        entry = _shown(f"{label}: mean of {len(members)} {what}", LEGEND_WIDTH)
        (line,) = ax.plot(grid, mean, label=entry)
        spread = {"minmax": (ys.min(0), ys.max(0)), "std": (mean - std, mean + std)}.get(band)
        if spread:
            ax.fill_between(grid, *spread, color=line.get_color(), alpha=0.2, linewidth=0)
            legend = f"shaded: {BAND_TITLES[band]} across seeds"
    fig.legend(title=legend, fontsize="small", loc="outside lower center")
    ylabel = _shown(f"mean {metric} of the last {WINDOW} episodes", LEGEND_WIDTH)
    ax.set(xlabel="environment steps", ylabel=ylabel)
    ax.set_title(_shown(title or "", TITLE_WIDTH))
    ax.grid(alpha=0.3)
    return fig


def plot_runs(
    run_dirs: Iterable[str | Path],
    out: str | Path,
    title: str | None = None,
    band: Band = "minmax",
    metric: str = "return",
    note: Callable[[str], None] = lambda message: None,
    labels: Sequence[str] | None = None,
) -> dict[str, int]:
    """Draw the runs in ``run_dirs`` (each once) into ``out``; returns the runs drawn per group.

    ``band`` is the band across a group's runs, ``metric`` the column drawn, ``out`` as
    :func:`resolve_out`, ``note`` as :func:`load_run`; ``labels``, if given, name the groups in
    the order their first runs come, one distinct label each. Raises :class:`PlotError` on bad
    input, having written nothing.

    Example:
        >>> import tempfile
        >>> d = Path(tempfile.mkdtemp())
        >>> _ = (d / "metrics.csv").write_text("step,return\\n10,-5.0\\n20,-4.0\\n")
        >>> plot_runs([d], d / "curves.png", title="one run")
        {'...': 1}
    """
    if band not in BANDS:
        raise PlotError(f"unknown band {band!r}; expected one of {', '.join(BANDS)}")
    path = resolve_out(out)
    unique = {os.path.realpath(d): d for d in run_dirs}.values()
    runs = [r for r in (load_run(d, metric, note) for d in unique) if len(r.steps)]
    if not runs:
        raise PlotError(f"no finished episodes with a {metric} in any of the runs")
    keys = [(r.algo, (r.env_id or "").replace("/", "-")) for r in runs]
    variants: dict[tuple[str | None, str], set[str]] = {}  # the labels of each algo and env
    for r, key in zip(runs, keys, strict=True):
        if r.from_summary:
            variants.setdefault(key, set()).add(r.label)
    groups: dict[str, list[Run]] = {}
    for r, key in zip(runs, keys, strict=True):
        same = set() if r.from_summary else variants.get(key, set())
        groups.setdefault(next(iter(same)) if len(same) == 1 else r.label, []).append(r)
    if labels is not None:
        groups = _relabel(groups, labels)
    fig = _draw(groups, band, metric, title)
    tmp = path.with_name(f".saei-plot-{os.getpid()}.tmp")  # short: path.name may be at NAME_MAX
    try:  # all or nothing: under a temporary name, then renamed
        fig.savefig(tmp, dpi=120, format=path.suffix[1:].lower())
        os.replace(tmp, path)
    except OSError as exc:
        raise PlotError(f"cannot write {path}: {os_error_reason(exc)}") from None
    finally:
        tmp.unlink(missing_ok=True)
    return {label: len(members) for label, members in groups.items()}


def _relabel(groups: dict[str, list[Run]], labels: Sequence[str]) -> dict[str, list[Run]]:
    if isinstance(labels, str):
        raise PlotError(f"labels must be a sequence of strings, not one string: {labels!r}")
    if len(labels) != len(groups):
        have = "; ".join(groups)
        raise PlotError(f"{len(groups)} group(s) to label, {len(labels)} label(s) given: {have}")
    for label in labels:  # matplotlib leaves a blank or "_..." label out of the legend
        if not label.strip() or label.startswith("_") or "\n" in label:
            raise PlotError(f"a label must be one line, not blank, not '_...': {label!r}")
    if len({" ".join(label.split()) for label in labels}) < len(labels):  # as the legend wraps
        raise PlotError(f"the labels must differ, received {', '.join(map(repr, labels))}")
    return dict(zip(labels, groups.values(), strict=True))


def _note(message: str) -> None:
    print(f"saei-plot: note: {message}", file=sys.stderr)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.exit(2, f"saei-plot: error: {message}\n")  # argparse's own adds the usage lines


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``saei-plot``; returns the exit status.

    Example:
        >>> import tempfile
        >>> d = Path(tempfile.mkdtemp())
        >>> _ = (d / "metrics.csv").write_text("step,return\\n10,-5.0\\n20,-4.0\\n")
        >>> main([str(d), "--out", str(d / "curves")])
        wrote .../curves.png: ... (1 run)
        0
    """
    parser = _Parser(prog="saei-plot", description="Plot saei-train learning curves.")
    parser.add_argument("dirs", nargs="+", type=Path, help="run directories")
    parser.add_argument("--out", type=Path, default=Path(DEFAULT_NAME), help="output file")
    parser.add_argument("--metric", default="return", help="column of metrics.csv to draw")
    parser.add_argument("--title", default=None)
    parser.add_argument("--band", choices=BANDS, default="minmax")
    parser.add_argument(
        "--labels",
        nargs="+",
        default=None,
        help="legend names of the groups, in the order of their first runs (after the dirs)",
    )
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, or a usage error already printed
        return int(exc.code or 0)
    try:
        out = resolve_out(args.out)
        counts = plot_runs(args.dirs, out, args.title, args.band, args.metric, _note, args.labels)
    except PlotError as exc:
        print(f"saei-plot: error: {exc}", file=sys.stderr)
        return 2
    drawn = ", ".join(f"{k} ({n} run{'s' if n > 1 else ''})" for k, n in counts.items())
    print(f"wrote {out}: {drawn}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
