"""The benchmarks' shared runner: the report names each seed's numbers."""

import json

from benchmarks import runner


def _run(path, seed, train, greedy):
    path.mkdir(parents=True)
    summary = {"seed": seed, "total_steps": 100, "episodes": 4, "final_mean_return_100": train}
    summary |= {"env_steps_per_s": 50.0, "wall_time_s": 2.0}
    (path / "summary.json").write_text(json.dumps(summary))
    found = {"trained_steps": 100, "episodes": 3, "max_steps": runner.MAX_EVAL_STEPS}
    (path / "eval_greedy.json").write_text(json.dumps(found | {"mean_return": greedy}))
    (path / "metrics.csv").write_text("step,episode,return,length\n")
    return path


def test_the_report_names_the_seed_of_each_per_seed_value(tmp_path):
    runs = [
        _run(tmp_path / f"seed{s}", s, t, g) for s, t, g in [(3, -90.0, -80.0), (7, -70.0, -60.5)]
    ]
    text = runner.runs_report({"dqn": runs}, 100, 3, "Acrobot, 100 steps", tmp_path / "f.png")
    row = next(line for line in text.splitlines() if line.startswith("| dqn"))
    assert "3: -90.0 / -80.0; 7: -70.0 / -60.5" in row
    assert (tmp_path / "results.md").read_text() in text
