"""Learning tests that hold on any CPU's float rounding: k of n seeds, each within a budget.

One seed's trajectory depends on the CPU's float rounding (``ATEN_CPU_CAPABILITY``
changes it on one machine), so a learning test never rests on one trajectory.
It trains seed after seed, scores each model every ``every`` env steps during
training and stops that seed as soon as a score reaches the target
(:func:`learn_until`); the test asks ``k`` of its seeds to get there within the
budget and stops once ``k`` have (:func:`seeds_that_learn`). Each test's
docstring gives the steps at which its seeds first reached the target here,
under the machine's own capability and under ``ATEN_CPU_CAPABILITY=default``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, EveryNTimesteps


class ScoreUntil(BaseCallback):
    """Scores the model each time it is called; training stops once a score reaches ``target``.

    Wrapped in SB3's ``EveryNTimesteps``, it is called every n env steps.
    ``scores`` holds ``(env steps, score)`` pairs in order.
    """

    def __init__(self, score: Callable[[BaseAlgorithm], float], target: float) -> None:
        super().__init__()
        self.score = score
        self.target = target
        self.scores: list[tuple[int, float]] = []

    def _on_step(self) -> bool:
        self.scores.append((self.num_timesteps, float(self.score(self.model))))
        return self.scores[-1][1] < self.target


def learn_until(
    model: BaseAlgorithm,
    budget: int,
    every: int,
    score: Callable[[BaseAlgorithm], float],
    target: float = math.inf,
) -> list[tuple[int, float]]:
    """Trains ``model`` for up to ``budget`` env steps, scoring it every ``every`` steps.

    Training stops at the first score ``>= target`` (never with the default,
    which traces a whole run). Scoring leaves the training trajectory as it is
    (a separate env, deterministic predictions).

    Returns:
        The ``(env steps, score)`` pairs, in order.
    """
    scores = ScoreUntil(score, target)
    model.learn(budget, callback=EveryNTimesteps(every, scores))
    return scores.scores


def seeds_that_learn(learns: Callable[[int], bool], seeds: Iterable[int], k: int) -> list[int]:
    """The seeds, tried in order, for which ``learns(seed)`` holds, stopping once ``k`` have."""
    learned: list[int] = []
    for seed in seeds:
        if learns(seed):
            learned.append(seed)
            if len(learned) == k:
                break
    return learned
