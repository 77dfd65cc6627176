"""Where a run stands: each seed's counters, the batch's clock and its record of invocations.

:class:`LoopState` is what a checkpoint keeps of the loop besides the
learners (see :mod:`agents.checkpoint`), and what ``summary.json`` reports:
the step, the updates, the training time, each seed's episodes and losses,
and ``segments``, one entry per invocation of a resumed run (its steps, time,
device, compile mode and batch size).
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from agents.metrics import MetricsLog


@dataclasses.dataclass
class SeedProgress:
    """One seed's episode, loss and per-step diagnostic counters (saved in its checkpoint)."""

    episode: int = 0
    recent: list[float] = dataclasses.field(default_factory=list)
    loss_sums: dict[str, float] = dataclasses.field(default_factory=dict)
    loss_n: int = 0
    stat_sums: dict[str, float] = dataclasses.field(default_factory=dict)
    stat_n: int = 0

    def add_episode(self, ret: float) -> float:
        """Count an episode; returns the mean of the last 100 returns."""
        self.episode += 1
        self.recent = [*self.recent[-99:], ret]
        return sum(self.recent) / len(self.recent)

    def add_losses(self, losses: dict[str, float]) -> None:
        """Count one update's losses."""
        for name, value in losses.items():
            self.loss_sums[name] = self.loss_sums.get(name, 0.0) + value
        self.loss_n += 1

    def take_losses(self) -> dict[str, float | None]:
        """Mean of each loss since the last call (``None`` where no update ran)."""
        means = {k: (v / self.loss_n if self.loss_n else None) for k, v in self.loss_sums.items()}
        self.loss_sums = {k: 0.0 for k in self.loss_sums}
        self.loss_n = 0
        return means

    def add_stats(self, stats: dict[str, float]) -> None:
        """Count one step's diagnostics (the agent's :meth:`~agents.base.Agent.act_stats`)."""
        for name, value in stats.items():
            self.stat_sums[name] = self.stat_sums.get(name, 0.0) + value
        self.stat_n += 1

    def take_stats(self, names: tuple[str, ...]) -> list[float | None]:
        """Mean of each diagnostic over the steps since the last call, in the order of ``names``.

        Example:
            >>> p = SeedProgress()
            >>> p.add_stats({"h": 1.0}); p.add_stats({"h": 0.5})
            >>> p.take_stats(("h",)), p.take_stats(("h",))
            ([0.75], [None])
        """
        n = self.stat_n
        means = [
            self.stat_sums[name] / n if n and name in self.stat_sums else None for name in names
        ]
        self.stat_sums, self.stat_n = {}, 0
        return means


@dataclasses.dataclass
class LoopState:
    """Where a batch stands: the clock its seeds share and each seed's counters.

    This invocation's clock starts when the state is made; :meth:`clock` reads
    it (at each checkpoint) into ``wall``, the training time that the records
    report: setup and the last checkpoint's own writing excluded.

    Args:
        progress: each seed's counters.
        history: each seed's earlier invocations (the ``segments`` of its checkpoint).
        settings: this invocation's, recorded in its segment (device, compile, ...).
        step: env steps taken by every seed.
        wall_time: seconds of training (setup excluded) before this invocation.
        updates: updates made for every seed.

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
            p.add_losses({name: values[k] for name, values in losses.items()})

    def add_stats(self, stats: dict[str, Any]) -> None:
        """Count one step's diagnostics: each name's value for every seed."""
        for k, p in enumerate(self.progress):
            p.add_stats({name: float(values[k]) for name, values in stats.items()})

    def log_episodes(self, final_info: dict[str, Any], eps: float, logs: list[MetricsLog]) -> None:
        """Count the episodes that ended at this step, a metrics row each."""
        stats = final_info["episode"]
        for k in np.flatnonzero(final_info["_episode"]):
            p = self.progress[k]
            ret, length = float(stats["r"][k]), int(stats["l"][k])
            mean100 = p.add_episode(ret)
            means = p.take_losses()
            loss, actor_loss = means.get("loss"), means.get("actor_loss")
            extras = p.take_stats(logs[k].extra_fields)
            logs[k].episode(
                self.step, p.episode, ret, length, mean100, eps, loss, actor_loss, extras
            )
            logs[k].scalars(self.step, {n: v for n, v in means.items() if v is not None})

    def mean_return(self) -> float:
        """The seeds' mean of their last 100 returns (NaN before the first episode)."""
        means = [sum(p.recent) / len(p.recent) for p in self.progress if p.recent]
        return float(np.mean(means)) if means else float("nan")

    def summary(self, k: int, total_steps: int) -> dict[str, Any]:
        """Seed ``k``'s counters for ``summary.json``, as of ``wall``."""
        recent, wall = self.progress[k].recent, self.wall
        return {
            "total_steps": self.step,
            "episodes": self.progress[k].episode,
            "final_mean_return_100": (sum(recent) / len(recent)) if recent else None,
            # over all segments of a resumed run (training time only, setup excluded),
            # per seed; the batch as a whole made seeds_in_batch times as many
            "env_steps_per_s": self.step / wall if wall > 0 else None,
            "wall_time_s": wall,
            "updates": self.updates,
            "complete": self.step >= total_steps,
            # this invocation's; segments has one entry per invocation
            **self.settings,
            "segments": self.segments(k),
        }


__all__ = ["LoopState", "SeedProgress"]
