"""``saei-plot DIR... [--out FILE.png] [--title T]``: learning curves.

Plots ``mean_return_100`` against env steps, as the paper's Figures 3 and 4.
Runs are grouped by label (default: the algorithm, plus the critic for
PSADPG); a group of several seeds is drawn as its mean with a shaded band of
one standard deviation, interpolated onto a common step grid.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np


def read_curve(run_dir: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(steps, mean_return_100) of one run's ``metrics.csv``.

    Example:
        >>> import tempfile
        >>> d = Path(tempfile.mkdtemp())
        >>> _ = (d / "metrics.csv").write_text("step,mean_return_100\\n10,-5.0\\n20,-4.0\\n")
        >>> read_curve(d)[1].tolist()
        [-5.0, -4.0]
    """
    path = Path(run_dir) / "metrics.csv"
    if not path.is_file():
        raise FileNotFoundError(f"no metrics.csv in {run_dir}")
    steps, values = [], []
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            steps.append(float(row["step"]))
            values.append(float(row["mean_return_100"]))
    return np.asarray(steps), np.asarray(values)


def run_label(run_dir: str | Path) -> str:
    """Label of a run: algorithm (and critic) from its ``summary.json``, else the folder name.

    Example:
        >>> run_label("runs/some_run")
        'some_run'
    """
    run_dir = Path(run_dir)
    summary = run_dir / "summary.json"
    if summary.is_file():
        data = json.loads(summary.read_text())
        cfg = data.get("config", {})
        algo = data.get("algo", "run")
    else:
        return run_dir.name
    if algo == "psadpg":
        return f"PSADPG ({cfg.get('critic', '?')} critic)"
    if algo == "dqn":
        extras = [x for x in ("double", "dueling") if cfg.get(x)]
        return "DQN" + (f" ({', '.join(extras)})" if extras else "")
    return str(algo)


def group_curves(
    curves: list[tuple[np.ndarray, np.ndarray]], points: int = 200
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and std of several curves on a common grid up to the shortest run.

    Example:
        >>> a = (np.array([0.0, 10.0]), np.array([0.0, 10.0]))
        >>> b = (np.array([0.0, 10.0]), np.array([2.0, 12.0]))
        >>> grid, mean, std = group_curves([a, b], points=3)
        >>> mean.tolist(), std.tolist()
        ([1.0, 6.0, 11.0], [1.0, 1.0, 1.0])
    """
    lo = max(c[0][0] for c in curves)
    hi = min(c[0][-1] for c in curves)
    grid = np.linspace(lo, hi, points)
    ys = np.stack([np.interp(grid, s, v) for s, v in curves])
    return grid, ys.mean(axis=0), ys.std(axis=0)


def plot_runs(
    run_dirs: list[str | Path], out: str | Path, title: str | None = None
) -> dict[str, int]:
    """Draw the grouped learning curves of ``run_dirs`` into the PNG ``out``.

    Returns the number of runs in each group.

    Example:
        >>> import tempfile
        >>> d = Path(tempfile.mkdtemp())
        >>> _ = (d / "metrics.csv").write_text("step,mean_return_100\\n10,-5.0\\n20,-4.0\\n")
        >>> list(plot_runs([d], d / "curves.png").values())
        [1]
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for d in run_dirs:
        steps, values = read_curve(d)
        if len(steps) == 0:
            continue
        groups.setdefault(run_label(d), []).append((steps, values))
    if not groups:
        raise ValueError("no finished episodes in any of the runs")
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for label, curves in sorted(groups.items()):
        if len(curves) == 1:
            ax.plot(curves[0][0], curves[0][1], label=label)
            continue
        grid, mean, std = group_curves(curves)
        (line,) = ax.plot(grid, mean, label=f"{label}, {len(curves)} seeds")
        ax.fill_between(grid, mean - std, mean + std, color=line.get_color(), alpha=0.2)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("mean return of the last 100 episodes")
    if title:
        ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return {k: len(v) for k, v in groups.items()}


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``saei-plot``; returns the exit status.

    Example:
        >>> main(["no/such/run"])  # prints one error line to stderr
        2
    """
    parser = argparse.ArgumentParser(
        prog="saei-plot", description="Plot saei-train learning curves."
    )
    parser.add_argument("dirs", nargs="+", type=Path, help="run directories")
    parser.add_argument("--out", type=Path, default=Path("learning_curves.png"))
    parser.add_argument("--title", default=None)
    args = parser.parse_args(argv)
    try:
        groups = plot_runs(args.dirs, args.out, args.title)
    except (FileNotFoundError, ValueError, KeyError) as exc:
        print(f"saei-plot: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.out}: " + ", ".join(f"{k} ({n} runs)" for k, n in groups.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
