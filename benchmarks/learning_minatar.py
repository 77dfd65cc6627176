"""MinAtar, five games: PSADPG vs DQN (the paper's Atari claims at CPU scale), resumable.

Each learner is one entry of :data:`LEARNERS`. A part is one learner on one
game: ours, its seeds batched in one ``saei-train`` (MinAtar's preset,
:func:`agents.config.minatar_overrides`), then ``saei-eval`` of each run,
greedy and sampled; SB3's, one seed trained and evaluated by
``benchmarks/minatar_sb3.py``. Every run goes to ``--frames`` frames (agent
steps; MinAtar has no frame skip): re-running a command extends the same
runs (``saei-train --resume``, SB3's checkpoints) and skips the parts whose
runs are trained and evaluated there. The plan line says how many parts are
left and the hours they need at the learners' measured rates. ``--jobs N``
runs N parts at once, longest first, their output in ``OUT/logs/``; Ctrl-C
stops them all, each run saved where it stopped (SB3: its last checkpoint).
Then :mod:`benchmarks.minatar_report` reports the runs asked for: the table
and the claims, the numbers in ``OUT/results-<figure name>.json``, the curves
in ``--figure`` (default ``OUT/minatar.png``).

    python benchmarks/learning_minatar.py --frames 500000 --jobs 2   # everything, 2 cores
    python benchmarks/learning_minatar.py --games Breakout --learners psadpg dqn --frames 20000
    python benchmarks/learning_minatar.py --report-only --learners psadpg dqn \\
        --figure docs/minatar.png                                    # report what exists
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Literal

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # `benchmarks` as a script

from agents.config import run_name
from agents.loop import COMPILE_MODES
from benchmarks import minatar_report
from benchmarks.runner import eval_command, evaluated, run_parts, train_command, trained_steps

GAMES = ("Breakout", "Asterix", "Freeway", "Seaquest", "SpaceInvaders")
SB3_GAMES = ("Breakout", "SpaceInvaders")
#: Evaluation episodes are cut here: MinAtar's envs have no time limit, and a
#: greedy policy that stalls (a Seaquest sub that never dives) never ends.
EVAL_MAX_STEPS = 5_000
SB3_SCRIPT = Path(__file__).resolve().with_name("minatar_sb3.py")


@dataclasses.dataclass(frozen=True)
class Learner:
    """One learner: a row per game of the table.

    ``kind`` ``"ours"`` runs ``saei-train ALGO``, ``"sb3"`` ``minatar_sb3.py
    ALGO`` (an SB3 class), each with ``flags`` (ours: of a run's first
    invocation). ``seeds`` are 0 to ``seeds - 1``. ``seconds_per_100k``: wall
    seconds per 100000 frames of one part (ours: all its seeds; SB3: one seed)
    with two parts on the two cores here (docs/minatar.md, "Budget"): the
    plan's estimate and ``--jobs``' order. The paper's claims are judged for the
    ``judged`` learners; a ``probe`` runs only when named in ``--learners``.
    """

    label: str
    kind: Literal["ours", "sb3"]
    algo: str
    flags: tuple[str, ...]
    seeds: int
    seconds_per_100k: float
    games: tuple[str, ...] = GAMES
    judged: bool = False
    probe: bool = False


LEARNERS = {
    "psadpg": Learner("PSADPG (one-hot)", "ours", "psadpg", (), 5, 1620, judged=True),
    "dqn": Learner("DQN", "ours", "dqn", (), 5, 950),
    "psadpg-icl": Learner(
        "PSADPG + ICL", "ours", "psadpg", ("--store", "interpolated"), 3, 1100, judged=True
    ),
    "sb3-dqn": Learner("SB3 DQN", "sb3", "DQN", (), 3, 350, SB3_GAMES),
    "sb3-td3": Learner("SB3 TD3 + OneHotReplayBuffer", "sb3", "TD3", (), 3, 1000, SB3_GAMES),
    # Does an entropy-regularised learner escape the bounds TD3's actor saturates at?
    "sb3-sac": Learner(
        "SB3 SAC + OneHotReplayBuffer", "sb3", "SAC", (), 3, 1100, SB3_GAMES, probe=True
    ),
}
#: The simplex learners' screening (issue 24): 3 seeds, Breakout, Freeway, SpaceInvaders.
SCREEN_GAMES = ("Breakout", "Freeway", "SpaceInvaders")
EXPECTED = ("--critic", "expected")


def _auto(ratio: float) -> tuple[str, ...]:
    return ("--ent-coef", "auto", "--target-entropy-ratio", str(ratio))


SCREENING = {
    "psadpg-exp": ("PSADPG expected", EXPECTED),
    "psadpg-exp-twin": ("PSADPG expected + twin", (*EXPECTED, "--twin-critics")),
    "psadpg-exp-ent0.3": ("PSADPG expected + alpha auto (0.3 log n)", (*EXPECTED, *_auto(0.3))),
    "psadpg-exp-ent0.6": ("PSADPG expected + alpha auto (0.6 log n)", (*EXPECTED, *_auto(0.6))),
    # Twin critics against the overestimation benchmarks/critic_diagnosis.py measured
    "psadpg-exp-ent0.6-twin": (
        "PSADPG expected + alpha auto (0.6 log n) + twin",
        (*EXPECTED, *_auto(0.6), "--twin-critics"),
    ),
    "psadpg-icl-ent": (
        "PSADPG + ICL + alpha auto (0.89 log n)",
        ("--store", "interpolated", "--ent-coef", "auto"),
    ),
}
LEARNERS |= {
    name: Learner(label, "ours", "psadpg", flags, 3, 1300, SCREEN_GAMES, probe=True)
    for name, (label, flags) in SCREENING.items()
}
SIMPLEX = "saei.integrations.sb3_simplex:"
LEARNERS |= {
    "sb3-td3-simplex": Learner(
        "SB3 TD3 + SimplexTD3Policy (floor noise)",
        "sb3",
        "TD3",
        ("--policy", SIMPLEX + "SimplexTD3Policy", "--simplex-floor"),
        3,
        1000,
        SCREEN_GAMES,
        probe=True,
    ),
    # An entropy bonus in the actor's objective (not the target's, unlike PSADPG's), at about
    # the alpha PSADPG's auto rule reached on Breakout (0.12 to 0.18)
    "sb3-td3-simplex-ent": Learner(
        "SB3 TD3 + SimplexTD3Policy (floor noise, ent_coef 0.15)",
        "sb3",
        "TD3",
        ("--policy", SIMPLEX + "SimplexTD3Policy", "--simplex-floor")
        + ("--kwargs", '{"policy_kwargs": {"ent_coef": 0.15}}'),
        3,
        1000,
        SCREEN_GAMES,
        probe=True,
    ),
    "sb3-sac-simplex": Learner(
        "SB3 SAC + SimplexSACPolicy",
        "sb3",
        "SAC",
        ("--policy", SIMPLEX + "SimplexSACPolicy"),
        3,
        1100,
        SCREEN_GAMES,
        probe=True,
    ),
}


def env_id(game: str) -> str:
    return f"MinAtar/{game}-v1"


@dataclasses.dataclass(frozen=True)
class Part:
    """What one command trains: a learner's seeds on one game (SB3: one seed)."""

    learner: str
    game: str
    seeds: tuple[int, ...]

    def name(self) -> str:
        seeds = f"{len(self.seeds)} seeds" if len(self.seeds) > 1 else f"seed {self.seeds[0]}"
        return f"{self.learner} {self.game} {seeds}"


def run_dirs(out: Path, learner: str, game: str, seeds: Sequence[int]) -> list[Path]:
    spec = LEARNERS[learner]
    name = spec.algo if spec.kind == "ours" else learner  # ours: as saei-train names them
    return [out / learner / run_name(name, env_id(game), s) for s in seeds]


def plan(args: argparse.Namespace) -> list[Part]:
    """The parts the games, learners and seeds asked for make."""
    parts = []
    for game in args.games:
        for learner in args.learners:
            if game not in LEARNERS[learner].games:
                continue
            seeds = args.seeds or range(LEARNERS[learner].seeds)
            if LEARNERS[learner].kind == "sb3":  # one seed per process
                parts += [Part(learner, game, (s,)) for s in seeds]
            else:
                parts.append(Part(learner, game, tuple(seeds)))
    return parts


def done(part: Part, args: argparse.Namespace) -> bool:
    """Whether every run of ``part`` is at ``--frames`` or beyond, and evaluated there."""
    return all(
        trained_steps(run) >= args.frames
        and all(evaluated(run, m, args.eval_episodes, EVAL_MAX_STEPS) for m in ("greedy", "sample"))
        for run in run_dirs(args.out, part.learner, part.game, part.seeds)
    )


def remaining_seconds(part: Part, args: argparse.Namespace) -> float:
    """Estimated wall time to take ``part`` from its least advanced run to ``--frames``.

    At the learner's ``seconds_per_100k``, scaled linearly with the seeds in
    the part (an upper bound: batched seeds share the per-step overhead).
    """
    spec = LEARNERS[part.learner]
    runs = run_dirs(args.out, part.learner, part.game, part.seeds)
    left = max(args.frames - min(map(minatar_report.reached, runs)), 0)
    scale = 1 if spec.kind == "sb3" else len(part.seeds) / spec.seeds
    return float(left / 100_000 * spec.seconds_per_100k * scale)


def plan_line(left: list[float], parts: int, frames: int, jobs: int) -> str:
    """The ``[plan]`` line: how many parts are left and the hours they need.

    >>> plan_line([3600.0, 1800.0], 3, 500_000, 2)
    '[plan] 2 of 3 parts left to 500000 frames: about 1.5 h of one core ... 1.0 h with --jobs 2'
    """
    hours, wall = sum(left) / 3600, max([sum(left) / jobs, *left]) / 3600
    return (
        f"[plan] {len(left)} of {parts} parts left to {frames} frames: about {hours:.1f} h "
        f"of one core at the measured rates, at least {wall:.1f} h with --jobs {jobs}"
    )


def commands(part: Part, args: argparse.Namespace) -> Iterator[list[str]]:
    """The commands of ``part``, each made once the one before it has run."""
    spec = LEARNERS[part.learner]
    runs = run_dirs(args.out, part.learner, part.game, part.seeds)
    if spec.kind == "sb3":
        numbers = f"--total-steps {args.frames} --checkpoint-every {args.checkpoint_every} "
        numbers += f"--eval-episodes {args.eval_episodes} --max-steps {EVAL_MAX_STEPS}"
        argv = [sys.executable, str(SB3_SCRIPT), spec.algo, "--env", env_id(part.game)]
        argv += ["--seed", str(part.seeds[0]), "--out", str(runs[0]), *numbers.split()]
        yield [*argv, *spec.flags]
        return
    flags = ["--checkpoint-every", str(args.checkpoint_every), *spec.flags]
    options = ["--compile", args.compile]
    if train := train_command(spec.algo, env_id(part.game), part.seeds, args.out / part.learner,
                              args.frames, flags, options):  # fmt: skip
        yield train
    for run in runs:
        for mode in ("greedy", "sample"):
            if evaluation := eval_command(run, mode, args.eval_episodes, EVAL_MAX_STEPS):
                yield evaluation


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--games", nargs="+", default=list(GAMES), choices=GAMES)
    default = [name for name, spec in LEARNERS.items() if not spec.probe]
    parser.add_argument("--learners", nargs="+", default=default, choices=LEARNERS)
    parser.add_argument("--seeds", type=int, nargs="+", help="override every learner's seeds")
    parser.add_argument("--frames", type=int, default=500_000)
    parser.add_argument("--full-budget", type=int, default=500_000, help="the claims' budget")
    parser.add_argument("--checkpoint-every", type=int, default=10_000)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument(
        "--compile", default="auto", choices=COMPILE_MODES, help="saei-train --compile"
    )
    parser.add_argument("--out", type=Path, default=Path("runs/minatar"))
    parser.add_argument("--figure", type=Path, help="learning curves (default OUT/minatar.png)")
    parser.add_argument("--report-only", action="store_true")
    parser.add_argument("--no-report", action="store_true", help="train and evaluate only")
    parser.add_argument("--jobs", type=int, default=1, help="parts run at once (one per core)")
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f"--jobs must be at least 1, got {args.jobs}")
    args.figure = args.figure or args.out / "minatar.png"
    return args


def report(args: argparse.Namespace, timings: dict[str, float]) -> str:
    """The report of the runs that the parts asked for have made (:mod:`minatar_report`)."""
    runs: dict[str, dict[str, list[Path]]] = {game: {} for game in args.games}
    for part in plan(args):
        dirs = run_dirs(args.out, part.learner, part.game, part.seeds)
        if present := [d for d in dirs if minatar_report.reached(d)]:
            runs[part.game].setdefault(part.learner, []).extend(present)
    labels = {name: spec.label for name, spec in LEARNERS.items()}
    judged = [name for name, spec in LEARNERS.items() if spec.judged]
    args.out.mkdir(parents=True, exist_ok=True)
    results = args.out / f"results-{args.figure.stem}.json"
    return minatar_report.write(
        runs, labels, judged, args.full_budget, args.figure, results, timings
    )


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    parts = plan(args)
    todo = sorted(
        (p for p in parts if not done(p, args)), key=lambda p: -remaining_seconds(p, args)
    )
    print(plan_line([remaining_seconds(p, args) for p in todo], len(parts), args.frames, args.jobs))
    timings: dict[str, float] = {}
    failed: list[str] = []
    if not args.report_only and todo:
        logs = args.out / "logs" if args.jobs > 1 else None
        timings, failed = run_parts({p.name(): commands(p, args) for p in todo}, args.jobs, logs)
    if not args.no_report:
        print(report(args, timings))
    if failed:
        sys.exit(f"failed parts: {', '.join(failed)} (their output: {args.out / 'logs'})")


if __name__ == "__main__":
    try:
        main()
    except KeyboardInterrupt:
        sys.exit("learning_minatar: interrupted; rerun the same command to resume")
