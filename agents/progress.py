"""Where a run stands: each seed's counters, the batch's clock and its record of invocations.

:class:`LoopState` is what a checkpoint keeps of the loop besides the learners (see
:mod:`agents.checkpoint`), and what ``summary.json`` reports: the step, the updates, the
training time, each seed's episodes and losses, and ``segments``, one entry per invocation of a
resumed run (its steps, time, device, compile mode and batch size).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterable
from typing import Any

import numpy as np

from agents.metrics import MetricsLog


@dataclasses.dataclass
class SeedProgress:
    """One seed's episodes, last 100 returns, and its loss and diagnostic sums since an episode.

    Example:
        >>> SeedProgress(episode=2, recent=[1.0, 2.0]).mean100()
        1.5
    """

    episode: int = 0
    recent: list[float] = dataclasses.field(default_factory=list)
    loss_sums: dict[str, float] = dataclasses.field(default_factory=dict)
    loss_n: int = 0
    stat_sums: dict[str, float] = dataclasses.field(default_factory=dict)
    stat_n: int = 0

    def mean100(self) -> float | None:
        """The mean of the last 100 returns (None before the first episode)."""
        return sum(self.recent) / len(self.recent) if self.recent else None


def _take(sums: dict[str, float], n: int, names: Iterable[str]) -> dict[str, float | None]:
    """Each name's mean over ``n`` counts (None where there is none); empties ``sums``."""
    means = {name: sums[name] / n if n and name in sums else None for name in names}
    sums.clear()
    return means


@dataclasses.dataclass
class LoopState:
    """Where a batch stands: the clock its seeds share and each seed's counters.

    ``history`` holds each seed's earlier invocations (its checkpoint's ``segments``),
    ``settings`` this invocation's (device, compile, ...), ``wall_time`` the training seconds
    before it. Its clock starts when the state is made; :meth:`clock` reads it into ``wall``.

    Example:
        >>> state = LoopState([SeedProgress()], [[]], {"device": "cpu"}, step=100, wall_time=2.0)
        >>> state.step += 50
        >>> state.wall = 5.0  # as if clock() had read 3 seconds
        >>> [(s["from_step"], s["to_step"], s["wall_time_s"]) for s in state.segments(0)]
        [(100, 150, 3.0)]
    """

    progress: list[SeedProgress]
    history: list[list[dict[str, Any]]]
    settings: dict[str, Any]
    step: int = 0
    wall_time: float = 0.0
    updates: int = 0

    def __post_init__(self) -> None:
        self.first_step, self.started, self.wall = self.step, time.perf_counter(), self.wall_time

    def clock(self) -> float:
        """Read the clock into ``wall``: seconds of training so far, over every invocation."""
        self.wall = self.wall_time + time.perf_counter() - self.started
        return self.wall

    def segments(self, k: int) -> list[dict[str, Any]]:
        """Seed ``k``'s invocations until ``wall``, this one included if it stepped."""
        if self.step == self.first_step:
            return list(self.history[k])
        this = {"from_step": self.first_step, "to_step": self.step}
        return [
            *self.history[k],
            {**this, "wall_time_s": self.wall - self.wall_time, **self.settings},
        ]

    def record(self, k: int, metrics_bytes: int) -> dict[str, Any]:
        """Seed ``k``'s ``loop`` entry of a checkpoint."""
        return {
            "step": self.step,
            "wall_time": self.wall,
            "updates": self.updates,
            "segments": self.segments(k),
            "progress": dataclasses.asdict(self.progress[k]),
            "metrics_bytes": metrics_bytes,
        }

    @classmethod
    def fresh(cls, k: int, settings: dict[str, Any]) -> LoopState:
        """The state of ``k`` seeds before their first step."""
        return cls([SeedProgress() for _ in range(k)], [[] for _ in range(k)], settings)

    @classmethod
    def restored(cls, loops: list[dict[str, Any]], settings: dict[str, Any]) -> LoopState:
        """The state the :meth:`record` of each seed (``loops``) was made from.

        Raises:
            KeyError, TypeError, ValueError: a record that is damaged.
        """
        return cls(
            [SeedProgress(**loop["progress"]) for loop in loops],
            [list(loop["segments"]) for loop in loops],
            settings,
            int(loops[0]["step"]),
            float(loops[0]["wall_time"]),
            int(loops[0]["updates"]),
        )

    def add_losses(self, losses: dict[str, list[float]]) -> None:
        """Count one update: each loss's value for every seed."""
        for k, p in enumerate(self.progress):
            for name, values in losses.items():
                p.loss_sums[name] = p.loss_sums.get(name, 0.0) + values[k]
            p.loss_n += 1

    def add_stats(self, stats: dict[str, Any]) -> None:
        """Count one step's diagnostics (:meth:`~agents.base.Agent.act_stats`) for every seed."""
        for k, p in enumerate(self.progress):
            for name, values in stats.items():
                p.stat_sums[name] = p.stat_sums.get(name, 0.0) + float(values[k])
            p.stat_n += 1

    def log_episodes(self, final_info: dict[str, Any], eps: float, logs: list[MetricsLog]) -> None:
        """Count the episodes that ended at this step, a metrics row each."""
        stats = final_info["episode"]
        for k in np.flatnonzero(final_info["_episode"]):
            p, log, ret = self.progress[k], logs[k], float(stats["r"][k])
            p.episode += 1
            p.recent = [*p.recent[-99:], ret]
            losses = _take(p.loss_sums, p.loss_n, list(p.loss_sums))
            extras = list(_take(p.stat_sums, p.stat_n, log.extra_fields).values())
            p.loss_n = p.stat_n = 0
            row = self.step, p.episode, ret, int(stats["l"][k]), sum(p.recent) / len(p.recent)
            log.episode(*row, eps, losses.get("loss"), losses.get("actor_loss"), extras)
            log.scalars(self.step, {n: v for n, v in losses.items() if v is not None})

    def mean_return(self) -> float:
        """The seeds' mean of their last 100 returns (NaN before the first episode)."""
        means = [m for p in self.progress if (m := p.mean100()) is not None]
        return float(np.mean(means)) if means else float("nan")

    def summary(self, k: int, total_steps: int) -> dict[str, Any]:
        """Seed ``k``'s counters for ``summary.json``, as of ``wall``."""
        return {
            "total_steps": self.step,
            "episodes": self.progress[k].episode,
            "final_mean_return_100": self.progress[k].mean100(),
            # over all segments of a resumed run (training time only, setup excluded),
            # per seed; the batch as a whole made seeds_in_batch times as many
            "env_steps_per_s": self.step / self.wall if self.wall > 0 else None,
            "wall_time_s": self.wall,
            "updates": self.updates,
            "complete": self.step >= total_steps,
            **self.settings,  # this invocation's; segments has one entry per invocation
            "segments": self.segments(k),
        }


__all__ = ["LoopState", "SeedProgress"]
