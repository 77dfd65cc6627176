"""The MinAtar benchmark's report: the table, the stability measures, the two claims, a figure.

It reads run directories only: ``metrics.csv`` through :func:`agents.metrics.read_curve` (as
``saei-plot`` does), ``summary.json``, ``eval_greedy.json`` and ``eval_sample.json``. On each
game the learners compare at their equal budget, the frames its least advanced run reached:
the training return is per seed the mean return of the last 100 episodes ended by then; the
spread over seeds is its standard deviation; the late spread is the standard deviation over
seeds of each seed's running mean averaged over the last fifth of the budget (10 of the 50
points), which is less subject to where a seed's last window happens to end; the largest
drop after peak is the largest fall of that running mean below its running peak, on 50 points
up to the budget; the evaluations are the mean returns of the final policies, of the runs
evaluated where they stand.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agents.metrics import read_curve, running_mean
from benchmarks.runner import MODES, markdown, mean_std, read_json, trained_steps

WINDOW = 100  # episodes in the running mean
POINTS = 50  # of each curve, up to the budget
LATE = POINTS // 5  # the points of the late spread: the last fifth of the budget
REFERENCE = "dqn"  # what the claims judge against
Row = dict[str, Any]


def reached(run: Path) -> int:
    """The frames ``run`` has reached: its last invocation's or its last episode's, if later."""
    steps = read_curve(run).steps if (run / "metrics.csv").is_file() else np.zeros(0)
    return max(trained_steps(run), int(steps.max(initial=0)))


def running_mean_at(run: Path, grid: NDArray[np.float64]) -> NDArray[np.float64]:
    """The mean return of the last :data:`WINDOW` episodes ended by each frame of ``grid``."""
    curve = read_curve(run)
    means = np.concatenate([[np.nan], running_mean(curve.returns, WINDOW)])
    return means[np.searchsorted(curve.steps, grid, side="right")]


def max_drop(curve: NDArray[np.float64]) -> float:
    """Largest fall of the running mean below its running peak (0 if it never falls).

    >>> max_drop(np.array([0.0, 1, 3, 2, 4, 1, 5])), max_drop(np.array([np.nan, 1.0]))
    (3.0, 0.0)
    """
    c = curve[~np.isnan(curve)]
    return float(np.max(np.maximum.accumulate(c) - c)) if len(c) else math.nan


def evaluations(run: Path) -> dict[str, Any]:
    """The evaluations of ``run`` (by mode) made where it stands."""
    found = {mode: read_json(run / f"eval_{mode}.json") for mode in MODES}
    return {m: e for m, e in found.items() if e and e["trained_steps"] >= reached(run)}


def summarise(runs: dict[str, list[Path]]) -> tuple[NDArray[np.float64], dict[str, Row]]:
    """One game's grid of frames and a row per learner, with its curves (``"curves"``)."""
    budget = min(reached(run) for dirs in runs.values() for run in dirs)
    grid = np.linspace(budget / POINTS, budget, POINTS)
    rows = {}
    for learner, dirs in runs.items():
        curves = np.stack([running_mean_at(run, grid) for run in dirs])
        evals = [evaluations(run) for run in dirs]
        final = curves[:, -1]
        row: Row = {"budget": budget, "seeds": len(dirs), "final": final.tolist()}
        row |= {"spread": float(np.std(final)), "drop": [max_drop(c) for c in curves]}
        late = np.mean(curves[:, -LATE:], axis=1)  # NaN where a seed has no episode, as final
        row |= {"late": late.tolist(), "late_spread": float(np.std(late))}
        row |= {m: [e[m]["mean_return"] for e in evals if m in e] for m in MODES}
        row["eval_steps"] = sorted({e[m]["trained_steps"] for e in evals for m in e})
        counts = ("cut_episodes", "episodes")
        cut = {m: [sum(e[m][k] for e in evals if m in e) for k in counts] for m in MODES}
        rows[learner] = row | {"cut": cut, "curves": curves}
    return grid, rows


def claims(rows: dict[tuple[str, str], Row], full: int, learner: str, label: str) -> list[str]:
    """The paper's two Atari claims, judged for ``learner`` (a PSADPG variant) against DQN."""
    games = [g for g, lrn in rows if lrn == learner and (g, REFERENCE) in rows]
    if not games:
        return [f"No game has both {label} and DQN runs yet: both claims unclear."]
    budget = min(rows[(g, learner)]["budget"] for g in games)
    at = (
        f"{'at this budget' if budget < full else 'at the full budget'} ({budget} frames of {full})"
    )
    who, half = "" if learner == "psadpg" else f", judged for {label}", len(games) / 2
    stable, near = [], []
    for g in games:
        p, d = rows[(g, learner)], rows[(g, REFERENCE)]
        stable.append((g, np.mean(p["drop"]), np.mean(d["drop"]), p["spread"], d["spread"]))
        near.append((g, np.mean(p["final"]), np.mean(d["final"]), np.std(d["final"])))
    more = sum(pd < dd and ps <= ds for _, pd, dd, ps, ds in stable)
    less = sum(pd > dd and ps > ds for _, pd, dd, ps, ds in stable)
    detail = "; ".join(
        f"{g}: drop {pd:.2f} vs {dd:.2f}, spread {ps:.2f} vs {ds:.2f}"
        for g, pd, dd, ps, ds in stable
    )
    verdict = "holds" if more > half else "fails" if less > half else "unclear"
    n_near = sum(p >= 0.8 * d or p >= d - s for _, p, d, s in near)
    near_detail = "; ".join(f"{g}: {p:.2f} vs {d:.2f} (± {s:.2f})" for g, p, d, s in near)
    return [
        f'- **"PSADPG performs more stable than DQN"**{who}: {verdict} {at}. {label} is more '
        f"stable (smaller mean largest drop *and* no larger seed spread) on {more} of "
        f"{len(games)} games, less stable on {less}. {label} vs DQN — {detail}.",
        f'- **"PSADPG almost achieves the result of DQN"**{who} (read as: its mean final '
        f"return >= 80% of DQN's, or within one DQN seed std): "
        f"{'holds' if n_near > half else 'fails'} {at}; it is on {n_near} of {len(games)} "
        f"games. Final training return, {label} vs DQN — {near_detail}.",
    ]


def eval_note(row: Row) -> str:
    """What a table row's evaluations lack: not every seed, or not at the row's budget.

    >>> eval_note({"budget": 100000, "seeds": 3, "greedy": [1.0, 2.0], "eval_steps": [500000]})
    'evaluated at 500000; 2 of 3 seeds evaluated, the others mid-stage'
    """
    notes = []
    if row["eval_steps"] and row["eval_steps"] != [row["budget"]]:
        notes.append(f"evaluated at {','.join(map(str, row['eval_steps']))}")
    if len(row["greedy"]) < row["seeds"]:
        notes.append(
            f"{len(row['greedy'])} of {row['seeds']} seeds evaluated, the others mid-stage"
        )
    return "; ".join(notes)


def table(rows: dict[tuple[str, str], Row], labels: dict[str, str]) -> list[str]:
    """The report's table, a line per game and learner, and the evaluation episodes cut short."""
    header = "game | learner | seeds | frames (equal budget) | training return | greedy eval | "
    header += "sampled eval | spread over seeds | late spread | largest drop after peak"
    cells = [
        [g, labels[lrn], r["seeds"], r["budget"], mean_std(r["final"]), mean_std(r["greedy"])]
        + [mean_std(r["sample"]), f"{r['spread']:.2f}", f"{r['late_spread']:.2f}"]
        + [mean_std(r["drop"])]
        for (g, lrn), r in rows.items()
    ]
    out = markdown(header, cells)
    notes = [f"{g} {labels[lrn]}: {note}" for (g, lrn), r in rows.items() if (note := eval_note(r))]
    if notes:  # below the table, where a rendered page shows them (an HTML comment hides them)
        out += ["", "Evaluations not of every seed at the row's budget: " + "; ".join(notes) + "."]
    cut = [
        f"{g} {labels[lrn]} {m} {n} of {of}"
        for (g, lrn), r in rows.items()
        for m, (n, of) in r["cut"].items()
        if n
    ]
    if cut:
        out += ["", "Evaluation episodes cut at their step cap (the policy stalled): "]
        out[-1] += "; ".join(cut) + "."
    return out


def write(
    runs: dict[str, dict[str, list[Path]]],
    labels: dict[str, str],
    judged: Sequence[str],
    full_budget: int,
    figure: Path,
    results: Path,
    timings: dict[str, float],
) -> str:
    """The report of ``runs`` (by game and learner, the runs that have reached a frame): its
    text, with the claims judged for the ``judged`` learners against DQN at ``full_budget``
    and the wall seconds of the parts run just now (``timings``); the learning curves with
    seed bands go to ``figure``, the rows to ``results`` (JSON). ``labels`` name the learners."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import EngFormatter

    rows: dict[tuple[str, str], Row] = {}
    fig, axes = plt.subplots(1, len(runs), figsize=(4.2 * len(runs), 3.6), squeeze=False)
    for ax, (game, present) in zip(axes[0], runs.items(), strict=True):
        ax.set_title(f"MinAtar/{game}-v1" if present else f"{game} (no runs)")
        if not present:
            continue
        grid, game_rows = summarise(present)
        for learner, row in game_rows.items():
            curves = row.pop("curves")
            with warnings.catch_warnings():  # points before the first episode of every seed
                warnings.simplefilter("ignore", RuntimeWarning)
                mean, std = np.nanmean(curves, 0), np.nanstd(curves, 0)
            ax.plot(grid, mean, label=f"{labels[learner]} ({len(curves)})")
            ax.fill_between(grid, mean - std, mean + std, alpha=0.2)
            rows[(game, learner)] = row
        ax.set_xlabel("frames")
        ax.xaxis.set_major_formatter(EngFormatter(sep=""))  # 300k, not 300000 (labels overlap)
    axes[0, 0].set_ylabel(f"training return (mean of last {WINDOW} episodes)")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(figure, dpi=110)
    plt.close(fig)
    numbers = {f"{g}/{lrn}": r for (g, lrn), r in rows.items()}
    results.write_text(json.dumps(numbers, indent=1) + "\n")
    out = table(rows, labels)
    for learner in [lrn for lrn in judged if any(k[1] == lrn for k in rows)] or judged[:1]:
        out += ["", *claims(rows, full_budget, learner, labels[learner])]
    if timings:
        out += ["", "Wall time of the parts this invocation ran:"]
        out += [f"- {name}: {seconds:.0f} s" for name, seconds in timings.items()]
    return "\n".join([*out, "", f"figure -> {figure}; numbers -> {results}"])
