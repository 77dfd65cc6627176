"""MinAtar, five games: PSADPG vs DQN (the paper's Atari claims at CPU scale), resumable.

A part is one learner of :data:`LEARNERS` on one game: ours, its seeds batched in one
``saei-train`` then ``saei-eval`` greedy and sampled; SB3's, one seed by ``minatar_sb3.py``.
Re-running extends the runs to ``--frames`` and skips finished parts; ``--jobs N`` runs N
parts at once, longest first (logs in ``OUT/logs/``). Then :mod:`benchmarks.minatar_report`
reports the runs asked for (numbers in ``OUT/results-<figure name>.json``).

    python benchmarks/learning_minatar.py --frames 500000 --jobs 2   # everything, 2 cores
    python benchmarks/learning_minatar.py --report-only --learners psadpg dqn \\
        --figure docs/minatar.png                                    # report what exists
"""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Literal

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # `benchmarks` as a script

from agents.config import run_name
from agents.loop import COMPILE_MODES
from benchmarks import minatar_report, runner
from benchmarks.runner import part_commands

GAMES = ("Breakout", "Asterix", "Freeway", "Seaquest", "SpaceInvaders")
SB3_GAMES = ("Breakout", "SpaceInvaders")
SCREEN_GAMES = ("Breakout", "Freeway", "SpaceInvaders")  # issue 24's screening
#: Evaluation episodes are cut here: MinAtar's envs have no time limit, and a greedy policy
#: that stalls (a Seaquest sub that never dives) never ends.
EVAL_MAX_STEPS = 5_000
SB3_SCRIPT = Path(__file__).resolve().with_name("minatar_sb3.py")


@dataclasses.dataclass(frozen=True)
class Learner:
    """``saei-train ALGO`` (``"ours"``) or ``minatar_sb3.py ALGO`` (``"sb3"``) with ``flags``
    (ours: of a run's first invocation), seeds 0 to ``seeds - 1``; ``seconds_per_100k`` of a
    part (ours: all its seeds), two parts on two cores (docs/minatar.md, "Budget"). The claims
    are judged for the ``judged``; a ``probe`` runs only when named in ``--learners``."""

    label: str
    kind: Literal["ours", "sb3"]
    algo: str
    flags: tuple[str, ...]
    seeds: int
    seconds_per_100k: float
    games: tuple[str, ...] = GAMES
    judged: bool = False
    probe: bool = False


def _screen(label: str, algo: str, flags: str) -> Learner:
    """A learner of issue 24's screening: ``saei-train psadpg``, or SB3's ``TD3`` or ``SAC``."""
    # seconds per 100000 frames: PSADPG as the screening measured it beside other work; the SB3
    # seeds as one of two processes on Breakout (docs/minatar.md, "Budget and how to continue")
    rate = {"psadpg": 2400, "TD3": 1250, "SAC": 1650}[algo]
    kind: Literal["ours", "sb3"] = "ours" if algo == "psadpg" else "sb3"
    return Learner(label, kind, algo, tuple(shlex.split(flags)), 3, rate, SCREEN_GAMES, probe=True)


EXPECTED, AUTO = "--critic expected", "--ent-coef auto --target-entropy-ratio"
AUTO_06 = f"{EXPECTED} {AUTO} 0.6"
TD3_SIMPLEX = "--policy saei.integrations.sb3_simplex:SimplexTD3Policy --simplex-floor"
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
    "psadpg-exp": _screen("PSADPG expected", "psadpg", EXPECTED),
    "psadpg-exp-twin": _screen("PSADPG expected + twin", "psadpg", f"{EXPECTED} --twin-critics"),
    "psadpg-exp-ent0.3": _screen(
        "PSADPG expected + alpha auto (0.3 log n)", "psadpg", f"{EXPECTED} {AUTO} 0.3"
    ),
    # the screening's best, confirmed with five seeds on every game (one seed per process:
    # --seeds S). Its rate, in s of one core per 100000 frames for three seeds, from the
    # confirmation (three processes on two cores): 1330 on SpaceInvaders, 1760 on Seaquest,
    # 1890 on Asterix (those two partly beside CI checks): the slower games' 1800, scaled to five
    "psadpg-exp-ent0.6": dataclasses.replace(
        _screen("PSADPG expected + alpha auto (0.6 log n)", "psadpg", AUTO_06),
        games=GAMES,
        seeds=5,
        judged=True,
        seconds_per_100k=1800 * 5 / 3,
    ),
    # Twin critics against the overestimation benchmarks/critic_diagnosis.py measured
    "psadpg-exp-ent0.6-twin": _screen(
        "PSADPG expected + alpha auto (0.6 log n) + twin", "psadpg", AUTO_06 + " --twin-critics"
    ),
    "psadpg-icl-ent": _screen(
        "PSADPG + ICL + alpha auto (0.89 log n)", "psadpg", "--store interpolated --ent-coef auto"
    ),
    "sb3-td3-simplex": _screen("SB3 TD3 + SimplexTD3Policy (floor noise)", "TD3", TD3_SIMPLEX),
    # An entropy bonus in the actor's objective (not the target's, unlike PSADPG's), at about
    # the alpha PSADPG's auto rule reached on Breakout (0.12 to 0.18)
    "sb3-td3-simplex-ent": _screen(
        "SB3 TD3 + SimplexTD3Policy (floor noise, ent_coef 0.15)",
        "TD3",
        TD3_SIMPLEX + """ --kwargs '{"policy_kwargs": {"ent_coef": 0.15}}'""",
    ),
    # ent_coef 0.15 kept H(p(s)) at 0.88 nats on Breakout at 500000 frames, with small action
    # gaps (critic_diagnosis.py): the coefficient learned toward the floor PSADPG did best with
    "sb3-td3-simplex-auto0.6": _screen(
        "SB3 TD3 + SimplexTD3Policy (floor noise, ent_coef auto to 0.6 log n)",
        "TD3",
        TD3_SIMPLEX
        + " --simplex-entropy-target --kwargs"
        + """ '{"policy_kwargs": {"ent_coef": "auto_0.15", "target_entropy_ratio": 0.6}}'""",
    ),
    "sb3-sac-simplex": _screen(
        "SB3 SAC + SimplexSACPolicy",
        "SAC",
        "--policy saei.integrations.sb3_simplex:SimplexSACPolicy",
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

    def runs(self, out: Path) -> list[Path]:
        spec = LEARNERS[self.learner]
        name = spec.algo if spec.kind == "ours" else self.learner  # ours: as saei-train names
        return [out / self.learner / run_name(name, env_id(self.game), s) for s in self.seeds]


def plan(args: argparse.Namespace) -> list[Part]:
    """The parts the games, learners and seeds asked for make."""
    parts = []
    for game in args.games:
        for learner in (lrn for lrn in args.learners if game in LEARNERS[lrn].games):
            seeds = tuple(args.seeds or range(LEARNERS[learner].seeds))
            sb3 = LEARNERS[learner].kind == "sb3"  # one SB3 seed per process
            parts += [Part(learner, game, g) for g in ([(s,) for s in seeds] if sb3 else [seeds])]
    return parts


def commands(part: Part, args: argparse.Namespace) -> Iterator[list[str]]:
    """The commands left to run for ``part``, each made once the one before it has run."""
    spec, game = LEARNERS[part.learner], env_id(part.game)
    evals = runner.MODES, args.eval_episodes, EVAL_MAX_STEPS
    if spec.kind == "ours":
        flags = ["--checkpoint-every", str(args.checkpoint_every), *spec.flags]
        out, options = args.out / part.learner, ["--compile", args.compile]
        yield from part_commands(
            spec.algo, game, part.seeds, out, args.frames, flags, options, *evals
        )
        return
    (run,) = part.runs(args.out)
    if runner.trained_steps(run) < args.frames or not all(
        runner.evaluated(run, mode, *evals[1:]) for mode in runner.MODES
    ):
        argv = [sys.executable, str(SB3_SCRIPT), spec.algo, "--env", game, "--seed"]
        argv += [str(part.seeds[0]), "--out", str(run), "--total-steps", str(args.frames)]
        argv += ["--checkpoint-every", str(args.checkpoint_every), "--eval-episodes"]
        yield [*argv, str(args.eval_episodes), "--max-steps", str(EVAL_MAX_STEPS), *spec.flags]


def remaining_seconds(part: Part, args: argparse.Namespace) -> float:
    """Wall seconds to take ``part``'s least advanced run to ``--frames``, at the learner's rate
    scaled with the part's seeds (batched seeds may share overhead; on these CPUs they trained
    no faster in aggregate, docs/minatar.md "Speed")."""
    spec = LEARNERS[part.learner]
    left = max(args.frames - min(map(minatar_report.reached, part.runs(args.out))), 0)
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
    parser.add_argument("--compile", default="auto", choices=COMPILE_MODES, help="of saei-train")
    parser.add_argument("--out", type=Path, default=Path("runs/minatar"))
    parser.add_argument("--figure", type=Path, help="learning curves (default OUT/minatar.png)")
    parser.add_argument("--report-only", action="store_true")
    parser.add_argument("--no-report", action="store_true", help="train and evaluate only")
    parser.add_argument("--jobs", type=runner.at_least_one, default=1, help="parts run at once")
    args = parser.parse_args(argv)
    args.figure = args.figure or args.out / "minatar.png"
    return args


def report(args: argparse.Namespace, timings: dict[str, float]) -> str:
    """The report (:mod:`minatar_report`) of the runs that the parts asked for have made."""
    runs: dict[str, dict[str, list[Path]]] = {game: {} for game in args.games}
    for part in plan(args):
        if present := [d for d in part.runs(args.out) if minatar_report.reached(d)]:
            runs[part.game].setdefault(part.learner, []).extend(present)
    labels = {name: spec.label for name, spec in LEARNERS.items()}
    judged = [name for name, spec in LEARNERS.items() if spec.judged]
    args.out.mkdir(parents=True, exist_ok=True)
    results = args.out / f"results-{args.figure.stem}.json"
    return minatar_report.write(
        runs, labels, judged, args.full_budget, args.figure, results, timings
    )


def unrun(args: argparse.Namespace) -> list[str]:
    """The ``LEARNER on GAME`` pairs asked for of which ``args.out`` holds no run yet."""
    held: dict[tuple[str, str], bool] = {}
    for part in plan(args):
        ran = any(map(minatar_report.reached, part.runs(args.out)))
        held[part.learner, part.game] = held.get((part.learner, part.game), False) or ran
    return [f"{learner} on {game}" for (learner, game), ran in held.items() if not ran]


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    parts = plan(args)
    todo = [p for p in parts if next(commands(p, args), None)]
    todo.sort(key=lambda p: -remaining_seconds(p, args))
    print(plan_line([remaining_seconds(p, args) for p in todo], len(parts), args.frames, args.jobs))
    if args.report_only and (missing := unrun(args)):
        print(
            f"learning_minatar: no runs of {', '.join(missing)} in {args.out}: train them "
            "first (the same command without --report-only) or leave them out",
            file=sys.stderr,
        )
        sys.exit(2)  # before the figure: a committed one is not drawn over with empty panels
    timings: dict[str, float] = {}
    failed: list[str] = []
    if not args.report_only and todo:
        parts_left = {p.name(): commands(p, args) for p in todo}
        logs = args.out / "logs" if args.jobs > 1 else None
        timings, failed = runner.run_parts(parts_left, args.jobs, logs)
    if not args.no_report:
        print(report(args, timings))
    if failed:
        sys.exit(
            f"parts not finished: {', '.join(failed)} (failed or interrupted, as printed above; "
            f"their output: {args.out / 'logs'}; the same command resumes them)"
        )


if __name__ == "__main__":
    try:
        main()
    except KeyboardInterrupt:
        sys.exit("learning_minatar: interrupted; rerun the same command to resume")
