"""One seed's ``metrics.csv`` (one row per episode): the writer and the one reader.

:class:`MetricsLog` appends each row and closes the file (any number of seeds stays within
``ulimit -n``); :meth:`MetricsLog.sync` returns the byte length the checkpoint records, so that
a resumed run truncates the rows written after its checkpoint. :func:`read_curve` reads a run
back for ``saei-plot`` and the benchmarks. TensorBoard (``--tensorboard DIR``) gets CleanRL's
names at each episode end: ``charts/episodic_return``, ``charts/episodic_length``,
``charts/epsilon``, ``losses/td_loss`` and ``losses/actor_loss`` (means since the last episode).
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from agents.rundir import os_error_reason

METRICS_FIELDS = tuple("step episode return length mean_return_100 epsilon loss actor_loss".split())
#: CleanRL's TensorBoard tag of each per-update loss.
TENSORBOARD_TAGS = {"loss": "losses/td_loss", "actor_loss": "losses/actor_loss"}


def _fmt(x: float | None) -> str:
    """A diagnostic to 6 significant digits (a 500000-frame run has some 10000 rows)."""
    return "" if x is None else format(float(x), ".6g")


class MetricsLog:
    """``metrics.csv`` of one run directory, plus TensorBoard scalars if asked for.

    Args:
        resume_bytes: ``None`` starts the file (header row), else it is truncated to this length.
        tensorboard_dir: where to write TensorBoard events (``None``: nowhere).
        extra_fields: the agent's per-episode diagnostics, after :data:`METRICS_FIELDS` (a
            resumed file keeps its own).

    Example:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as d:
        ...     log = MetricsLog(Path(d) / "metrics.csv")
        ...     log.episode(10, 1, 5.0, 10, 5.0, 0.9, None, None)
        ...     log.close()
        ...     (Path(d) / "metrics.csv").read_text().splitlines()[1]
        '10,1,5.0,10,5.0,0.9,,'
    """

    def __init__(
        self,
        path: Path,
        resume_bytes: int | None = None,
        tensorboard_dir: Path | None = None,
        extra_fields: tuple[str, ...] = (),
    ) -> None:
        self.path = path
        self.extra_fields = extra_fields
        if resume_bytes is None:
            self._append(METRICS_FIELDS + extra_fields, mode="w")
        else:
            os.truncate(path, resume_bytes)
            with open(path, newline="", encoding="utf-8") as f:  # a run keeps its own columns
                self.extra_fields = tuple(next(csv.reader(f), [])[len(METRICS_FIELDS) :])
        self._tb: Any = None
        if tensorboard_dir is not None:
            from torch.utils.tensorboard import SummaryWriter

            self._tb = SummaryWriter(str(tensorboard_dir))

    def _append(self, row: tuple[Any, ...], mode: str = "a") -> None:
        with open(self.path, mode, newline="", encoding="utf-8") as f:
            csv.writer(f).writerow(row)

    def episode(
        self,
        step: int,
        episode: int,
        ret: float,
        length: int,
        mean100: float,
        epsilon: float,
        loss: float | None,
        actor_loss: float | None,
        extras: Sequence[float | None] = (),
    ) -> None:
        """Append the row of an episode that ended at ``step``; ``extras`` of ``extra_fields``."""
        self._append(
            (step, episode, repr(ret), length, repr(mean100))
            + (_fmt(epsilon), _fmt(loss), _fmt(actor_loss))
            + tuple(_fmt(x) for x in extras)
        )
        if self._tb is not None:
            self._tb.add_scalar("charts/episodic_return", ret, step)
            self._tb.add_scalar("charts/episodic_length", length, step)
            self._tb.add_scalar("charts/epsilon", epsilon, step)
            for name, x in zip(self.extra_fields, extras, strict=True):
                if x is not None:
                    self._tb.add_scalar(f"charts/{name}", x, step)

    def scalars(self, step: int, values: dict[str, float]) -> None:
        """TensorBoard-only scalars (losses by their :data:`TENSORBOARD_TAGS` names)."""
        if self._tb is None:
            return
        for name, value in values.items():
            self._tb.add_scalar(TENSORBOARD_TAGS.get(name, f"charts/{name}"), value, step)

    def sync(self) -> int:
        """Fsync the csv file (and flush TensorBoard); returns the file's length in bytes."""
        with open(self.path, "ab") as f:
            os.fsync(f.fileno())
            size = os.fstat(f.fileno()).st_size
        if self._tb is not None:
            self._tb.flush()
        return size

    def close(self) -> None:
        """Close the TensorBoard writer (the csv file is never held open)."""
        if self._tb is not None:
            self._tb.close()


class MetricsError(ValueError):
    """A missing or damaged ``metrics.csv``; the message is one line naming the file."""


class Curve(NamedTuple):
    """One run's ``metrics.csv``: a float array per column (an empty cell is NaN), a row each.

    ``steps`` (never decreasing) and ``returns`` are also in ``columns``; ``partial``: a last
    row cut short (the run was killed while writing it) was skipped.
    """

    steps: NDArray[np.float64]
    returns: NDArray[np.float64]
    columns: dict[str, NDArray[np.float64]]
    partial: bool = False


def _no_metrics(run_dir: Path) -> str:
    if run_dir.is_file():
        return f"no metrics.csv in {run_dir}: it is a file, not a run directory"
    if not run_dir.exists():
        return f"no metrics.csv in {run_dir}: no such run directory"
    runs = sorted(str(p.parent) for p in run_dir.glob("*/metrics.csv"))
    if runs:
        return f"no metrics.csv in {run_dir}: it holds runs; pass them instead: {' '.join(runs)}"
    return f"no metrics.csv in {run_dir}"


def read_curve(run_dir: str | Path) -> Curve:
    """Read the ``metrics.csv`` of the run directory ``run_dir`` (needs ``step`` and ``return``).

    A last row cut short (no final newline) is skipped; an empty file has no episode yet.

    Raises:
        MetricsError: no such directory or file (for a batch's parent directory the message
            names the runs inside), or a damaged file (the message names the file and line).

    Example:
        >>> import tempfile
        >>> d = Path(tempfile.mkdtemp())
        >>> _ = (d / "metrics.csv").write_text("step,return,loss\\n10,-5,\\n20,-4,0.5\\n30,-")
        >>> curve = read_curve(d)
        >>> curve.steps.tolist(), curve.returns.tolist(), curve.columns["loss"].tolist()
        ([10.0, 20.0], [-5.0, -4.0], [nan, 0.5])
    """
    run_dir = Path(run_dir)
    path = run_dir / "metrics.csv"
    try:
        text = path.read_text(encoding="utf-8")
    except (FileNotFoundError, NotADirectoryError):
        raise MetricsError(_no_metrics(run_dir)) from None
    except OSError as exc:
        raise MetricsError(f"cannot read {path}: {os_error_reason(exc)}") from None
    except UnicodeDecodeError as exc:
        raise MetricsError(f"cannot read {path}: not UTF-8 text ({exc.reason})") from None
    *lines, last = text.split("\n")
    rows = csv.reader(lines)
    header = next(rows, [])
    cells: dict[str, list[float]] = {name: [] for name in header}
    for name in ("step", "return"):
        if header and name not in cells:
            raise MetricsError(f"{path} has no {name} column (header: {','.join(header)})")
    if len(cells) != len(header):
        raise MetricsError(f"{path} names a column twice (header: {','.join(header)})")
    for line, row in enumerate(rows, start=2):
        if len(row) != len(header):
            raise MetricsError(
                f"{path} line {line}: {len(row)} fields where the header has {len(header)}"
            )
        for name, x in zip(header, row, strict=True):
            try:
                cells[name].append(float(x) if x else math.nan)
            except ValueError:
                raise MetricsError(f"{path} line {line}: {name} {x!r} is not a number") from None
    columns = {name: np.asarray(v, dtype=np.float64) for name, v in cells.items()}
    steps = columns.get("step", np.zeros(0))
    bad = ~np.isfinite(steps) | (np.diff(steps, prepend=-np.inf) < 0)
    if bad.any():
        i = int(np.argmax(bad))
        why = f"after {steps[i - 1]:g} (two runs writing into one file?)"
        why = why if np.isfinite(steps[i]) else "is not a finite number"
        raise MetricsError(f"{path} line {i + 2}: step {steps[i]:g} {why}")
    return Curve(steps, columns.get("return", np.zeros(0)), columns, partial=last != "")


def running_mean(values: ArrayLike, window: int = 100) -> NDArray[np.float64]:
    """The mean of the last ``window`` values at each index (``mean_return_100`` of the returns).

    Example:
        >>> running_mean([1.0, 3.0, 5.0, 7.0], window=2).tolist()
        [1.0, 2.0, 4.0, 6.0]
    """
    if window < 1:
        raise ValueError(f"window must be at least 1, got {window}")
    v = np.asarray(values, dtype=np.float64)
    total = np.concatenate([[0.0], np.cumsum(v)])
    end = np.arange(1, len(v) + 1)
    start = np.maximum(end - window, 0)
    return (total[end] - total[start]) / (end - start)  # type: ignore[no-any-return]


__all__ = ["METRICS_FIELDS", "TENSORBOARD_TAGS", "Curve", "MetricsError", "MetricsLog"]
__all__ += ["read_curve", "running_mean"]
