"""saei-plot: seeds grouped into one curve with a band, --metric, damaged input, bad --out."""

import errno
import json
import os
from pathlib import Path

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from agents import plot
from agents.metrics import read_curve
from agents.plot import PlotError, load_run, main, plot_runs, resolve_out

HEADER = "step,episode,return,length,mean_return_100,loss\n"
TOO_LONG = "x" * 300  # longer than any file system's NAME_MAX


def write_run(
    d: Path,
    steps,
    values,
    algo="psadpg",
    env="Acrobot-v1",
    seed=0,
    summary=True,
    **cfg,
) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    rows = [
        f"{s},{i + 1},{v},{10},{v},0.5\n"
        for i, (s, v) in enumerate(zip(steps, values, strict=True))
    ]
    (d / "metrics.csv").write_text(HEADER + "".join(rows))
    if summary:
        cfg = {"critic": "concat", **cfg} if algo == "psadpg" else cfg
        data = {"algo": algo, "env_id": env, "seed": seed, "config": {"env_id": env, **cfg}}
        (d / "summary.json").write_text(json.dumps(data))
    return d


@pytest.fixture
def figures(monkeypatch):
    """The figures saei-plot saves, kept for inspection."""
    saved: list[Figure] = []
    real = Figure.savefig

    def savefig(self, *a, **kw):
        saved.append(self)
        return real(self, *a, **kw)

    monkeypatch.setattr(Figure, "savefig", savefig)
    return saved


def err_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    errors = [e for e in err if "error" in e]
    assert len(errors) == 1 and errors[0].startswith("saei-plot: error: "), err
    assert "Traceback" not in "\n".join(err)
    return errors[0]


def tree(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


# --- grouping and the band ------------------------------------------------------------------


def test_seeds_drawn_as_one_curve_with_a_min_max_band(tmp_path, figures, capsys):
    """Each seed's curve is the running mean of its returns; the group is their mean."""
    steps = [0, 100, 200]
    offsets = [0.0, 3.0, 9.0]
    dirs = [
        write_run(tmp_path / f"psadpg-Acrobot-v1-seed{s}", steps, [o - 100, o - 90, o - 80], seed=s)
        for s, o in enumerate(offsets)
    ]
    out = tmp_path / "c.png"
    assert main([*map(str, dirs), "--out", str(out)]) == 0
    assert capsys.readouterr().out.strip() == (
        f"wrote {out}: PSADPG (concat critic), Acrobot-v1 (3 runs)"
    )
    (ax,) = figures[0].axes
    (line,) = ax.lines
    assert line.get_label() == "PSADPG (concat critic), Acrobot-v1: mean of 3 seeds"
    x, y = line.get_data()
    assert len(x) == plot.GRID_POINTS and x[0] == 0 and x[-1] == 200
    # running means per seed: o - 100, o - 95, o - 90; the mean offset is 4
    np.testing.assert_allclose(y, np.interp(x, steps, [-96.0, -91.0, -86.0]))
    (band,) = ax.collections
    ys = band.get_paths()[0].vertices[:, 1]
    assert ys.min() == pytest.approx(-100.0) and ys.max() == pytest.approx(-81.0)
    (legend,) = figures[0].legends  # below the axes
    assert legend.get_title().get_text() == "shaded: min-max across seeds"
    assert out.stat().st_size > 1000


def test_std_band(tmp_path, figures):
    dirs = [write_run(tmp_path / f"r{s}", [0, 10], [v, v], seed=s) for s, v in enumerate([0, 2])]
    plot_runs(dirs, tmp_path / "c.png", band="std")
    (ax,) = figures[0].axes
    ys = ax.collections[0].get_paths()[0].vertices[:, 1]
    assert ys.min() == pytest.approx(0.0) and ys.max() == pytest.approx(2.0)
    assert "1 std" in figures[0].legends[0].get_title().get_text()


def test_no_band(tmp_path, figures):
    dirs = [write_run(tmp_path / f"r{s}", [0, 10], [s, s], seed=s) for s in range(2)]
    assert main([*map(str, dirs), "--band", "none", "--out", str(tmp_path / "c")]) == 0
    (ax,) = figures[0].axes
    assert len(ax.collections) == 0 and figures[0].legends[0].get_title().get_text() == ""


def test_grid_spans_the_steps_every_seed_reached(tmp_path, figures):
    a = write_run(tmp_path / "a", [50, 1000], [0, 1], seed=0)
    b = write_run(tmp_path / "b", [10, 600], [0, 1], seed=1)
    plot_runs([a, b], tmp_path / "c.png")
    x = figures[0].axes[0].lines[0].get_xdata()
    assert x[0] == 50 and x[-1] == 600


def test_groups_by_summary_not_folder_names(tmp_path, figures):
    runs = [
        write_run(tmp_path / "x", [0, 1], [1, 1], seed=0),
        write_run(tmp_path / "y", [0, 1], [2, 2], seed=1),
        # named like a PSADPG run, but its summary says DQN
        write_run(tmp_path / "psadpg-Acrobot-v1-seed2", [0, 1], [3, 3], algo="dqn", seed=2),
        write_run(tmp_path / "z", [0, 1], [4, 4], algo="dqn", seed=3, double=True),
        write_run(tmp_path / "w", [0, 1], [5, 5], critic="expected", seed=4),
        write_run(tmp_path / "v", [0, 1], [6, 6], env="CartPole-v1", seed=5),
        write_run(tmp_path / "u", [0, 1], [7, 7], store="interpolated", seed=6),  # ICL
    ]
    assert plot_runs(runs, tmp_path / "c.png") == {
        "PSADPG (concat critic), Acrobot-v1": 2,
        "DQN, Acrobot-v1": 1,
        "DQN (double), Acrobot-v1": 1,
        "PSADPG (expected critic), Acrobot-v1": 1,
        "PSADPG (concat critic), CartPole-v1": 1,
        "PSADPG (concat critic, store interpolated), Acrobot-v1": 1,
    }
    ax = figures[0].axes[0]
    colours = [line.get_color() for line in ax.lines]
    assert len(set(colours)) == len(colours) == 6


def test_sb3_runs_are_labelled_by_what_their_summary_records(tmp_path, figures):
    """An algorithm saei-train does not know (benchmarks/minatar_sb3.py's SB3 runs): every
    setting its summary's config records, so two policies on one algorithm are two curves."""

    def sb3_run(name, seed, **config):
        d = write_run(tmp_path / name, [0, 1], [seed, seed], algo="TD3", summary=False)
        data = {"algo": "TD3", "env_id": "MinAtar/Breakout-v1", "seed": seed}
        (d / "summary.json").write_text(json.dumps(data | ({"config": config} if config else {})))
        return d

    simplex = {"policy": "SimplexTD3Policy", "simplex_floor": True, "ent_coef": 0.15}
    runs = [sb3_run("a", 0, policy="MlpPolicy"), sb3_run("b", 1, **simplex)]
    runs += [sb3_run("c", 2, **simplex), sb3_run("d", 3)]  # an older summary: no config
    assert plot_runs(runs, tmp_path / "c.png") == {
        "TD3, MinAtar/Breakout-v1": 2,  # the defaults are not named
        "TD3 (SimplexTD3Policy, simplex_floor, ent_coef 0.15), MinAtar/Breakout-v1": 2,
    }


def test_labels_name_the_groups_in_the_order_their_runs_come(tmp_path, figures, capsys):
    """Two variants of one algorithm and env (as the TD3 runs whose older summaries record no
    config) are named by --labels, in the order their first runs are given."""
    a = write_run(tmp_path / "a", [0, 1], [1.0, 2.0], algo="TD3", env="MinAtar/Breakout-v1")
    b = write_run(tmp_path / "b", [0, 1], [3.0, 4.0], algo="TD3", env="MinAtar/Breakout-v1", seed=1)
    c = write_run(
        tmp_path / "c", [0, 1], [5.0, 6.0], algo="TD3", env="MinAtar/Breakout-v1", ent_coef=0.15
    )
    out = tmp_path / "c.png"
    assert (
        main([str(c), str(a), str(b), "--labels", "fixed 0.15", "no bonus", "--out", str(out)]) == 0
    )
    assert capsys.readouterr().out.strip() == f"wrote {out}: fixed 0.15 (1 run), no bonus (2 runs)"
    labels = [line.get_label() for line in figures[0].axes[0].lines]
    assert labels == ["fixed 0.15", "no bonus: mean of 2 seeds"]


@pytest.mark.parametrize(
    "labels, match",
    [
        (["one"], "2 group(s) to label, 1 label(s) given: PSADPG (concat critic), Acrobot-v1; "),
        (["x", "y", "z"], "2 group(s) to label, 3 label(s) given"),
        (["same", "same"], "the labels must differ, received 'same', 'same'"),
        (["a  b", "a b"], "the labels must differ, received 'a  b', 'a b'"),  # one in the legend
        (["", "b"], "a label must be one line, not blank, not '_...': ''"),
        (["_hidden", "b"], "a label must be one line, not blank, not '_...': '_hidden'"),
        (["a\nb", "c"], "a label must be one line, not blank, not '_...': 'a\\nb'"),
    ],
)
def test_bad_labels_are_one_line_and_write_nothing(tmp_path, capsys, labels, match):
    a = write_run(tmp_path / "a", [0, 1], [1.0, 2.0])
    b = write_run(tmp_path / "b", [0, 1], [1.0, 2.0], env="CartPole-v1")
    out = tmp_path / "c.png"
    assert main([str(a), str(b), "--labels", *labels, "--out", str(out)]) == 2
    assert match in err_line(capsys)
    assert not out.exists()


def test_labels_as_one_string_are_refused(tmp_path):
    a = write_run(tmp_path / "a", [0, 1], [1.0, 2.0])
    with pytest.raises(PlotError, match="labels must be a sequence of strings, not one string"):
        plot_runs([a], tmp_path / "c.png", labels="AB")
    assert not (tmp_path / "c.png").exists()


def test_dollar_signs_are_drawn_as_written_not_as_maths(tmp_path, figures):
    """matplotlib reads $...$ as mathtext (and fails on bad mathtext): labels and titles are
    text, so their $ are escaped."""
    a = write_run(tmp_path / "a", [0, 1], [1.0, 2.0])
    assert plot_runs([a], tmp_path / "c.png", title="cost in $, $x^$", labels=["$5 $bad^$"])
    ax = figures[0].axes[0]
    assert ax.get_title() == r"cost in \$, \$x^\$"
    assert ax.lines[0].get_label() == r"\$5 \$bad^\$"


def test_long_labels_and_titles_are_wrapped_inside_the_figure(tmp_path, figures):
    """An SB3 variant's label (every flag its summary records) and a long title fit the
    figure's width instead of being cut at its edges."""
    config = {"policy": "SimplexTD3Policy", "simplex_floor": True, "ent_coef": "auto_0.15"}
    config |= {"simplex_entropy_target": True, "target_entropy_ratio": 0.6}
    runs = [
        write_run(tmp_path / f"s{s}", [0, 1], [s, s], algo="TD3", seed=s, **config) for s in (0, 1)
    ]
    runs.append(write_run(tmp_path / "dqn", [0, 1], [0, 1], algo="DQN"))
    plot_runs(runs, tmp_path / "c.png", title="learned against fixed entropy coefficients " * 3)
    fig = figures[0]
    canvas = FigureCanvasAgg(fig)  # laid out and drawn as savefig drew it
    canvas.draw()
    renderer = canvas.get_renderer()
    for artist in (fig.legends[0], fig.axes[0].title):
        box = artist.get_window_extent(renderer)
        assert fig.bbox.x0 <= box.x0 and box.x1 <= fig.bbox.x1, (artist, box, fig.bbox)


def test_single_run_drawn_as_its_curve(tmp_path, figures):
    d = write_run(tmp_path / "r", [10, 20, 35], [-5, -4, -2])
    assert plot_runs([d], tmp_path / "c.png", title="r") == {
        "PSADPG (concat critic), Acrobot-v1": 1
    }
    (ax,) = figures[0].axes
    assert len(ax.collections) == 0 and ax.get_title() == "r"
    assert ax.lines[0].get_xdata().tolist() == [10, 20, 35]


def test_folder_name_fallback_without_summary(tmp_path, capsys):
    dirs = [
        write_run(tmp_path / f"dqn-ALE-Amidar-v5-seed{s}", [0, 1], [s, s], summary=False)
        for s in range(2)
    ]
    odd = write_run(tmp_path / "my run", [0, 1], [0, 0], summary=False)
    r = load_run(dirs[1])
    assert (r.algo, r.env_id, r.seed, r.label) == ("dqn", "ALE-Amidar-v5", 1, "DQN, ALE-Amidar-v5")
    assert plot_runs([*dirs, odd], tmp_path / "c.png") == {"DQN, ALE-Amidar-v5": 2, "my run": 1}


def test_run_without_summary_joins_its_group(tmp_path, figures):
    """A seed still training (no summary.json yet) joins the finished seeds of its group."""
    done = [
        write_run(
            tmp_path / f"psadpg-ALE-Amidar-v5-seed{s}", [0, 9], [s, s], env="ALE/Amidar-v5", seed=s
        )
        for s in range(2)
    ]
    going = write_run(tmp_path / "psadpg-ALE-Amidar-v5-seed2", [0, 5], [2, 2], summary=False)
    assert plot_runs([*done, going], tmp_path / "c.png") == {
        "PSADPG (concat critic), ALE/Amidar-v5": 3
    }
    assert figures[0].axes[0].lines[0].get_label().endswith("mean of 3 seeds")


def test_run_without_summary_ambiguous_stands_alone(tmp_path):
    a = write_run(tmp_path / "a", [0, 9], [0, 0], critic="concat")
    b = write_run(tmp_path / "b", [0, 9], [0, 0], critic="expected")
    c = write_run(tmp_path / "psadpg-Acrobot-v1-seed7", [0, 9], [0, 0], summary=False)
    d = write_run(tmp_path / "dqn-Acrobot-v1-seed7", [0, 9], [0, 0], summary=False)
    assert plot_runs([a, b, c, d], tmp_path / "c.png") == {
        "PSADPG (concat critic), Acrobot-v1": 1,
        "PSADPG (expected critic), Acrobot-v1": 1,
        "PSADPG, Acrobot-v1": 1,
        "DQN, Acrobot-v1": 1,
    }


@pytest.mark.parametrize("text", ["{", "[]", '{"algo": 3}', "\xff"])
def test_unreadable_summary_falls_back_with_a_note(tmp_path, capsys, text):
    d = write_run(tmp_path / "psadpg-Acrobot-v1-seed0", [0, 1], [0, 0])
    (d / "summary.json").write_bytes(text.encode("latin-1"))
    assert main([str(d), "--out", str(tmp_path / "c.png")]) == 0
    captured = capsys.readouterr()
    assert "summary.json is unreadable" in captured.err
    assert "PSADPG, Acrobot-v1 (1 run)" in captured.out


def test_runs_without_episodes_left_out(tmp_path, capsys):
    a = write_run(tmp_path / "a", [0, 1], [0, 0])
    b = write_run(tmp_path / "b", [], [])
    assert main([str(a), str(b), "--out", str(tmp_path / "c.png")]) == 0
    assert "no finished episode yet" in capsys.readouterr().err
    assert main([str(b), "--out", str(tmp_path / "d.png")]) == 2
    assert "no finished episodes" in err_line(capsys)
    assert not (tmp_path / "d.png").exists()


def test_same_directory_twice_counted_once(tmp_path):
    d = write_run(tmp_path / "a", [0, 1], [0, 0])
    assert plot_runs([d, tmp_path / "." / "a"], tmp_path / "c.png") == {
        "PSADPG (concat critic), Acrobot-v1": 1
    }


def test_seeds_with_no_common_steps(tmp_path, capsys):
    a = write_run(tmp_path / "a", [0, 10], [0, 0], seed=0)
    b = write_run(tmp_path / "b", [20, 30], [0, 0], seed=1)
    assert main([str(a), str(b), "--out", str(tmp_path / "c.png")]) == 2
    assert "share no steps" in err_line(capsys)


# --- damaged metrics.csv (item 10) ---------------------------------------------------------


@pytest.mark.parametrize("cut", ["3", "30,", "30,3,-1", "30,3,-1.5,10,-4", "30,3,-1.5,10,-4.5,0."])
def test_partial_last_row_skipped(tmp_path, capsys, cut):
    d = write_run(tmp_path / "r", [10, 20], [-5, -4])
    with open(d / "metrics.csv", "a") as f:
        f.write(cut)
    assert read_curve(d).returns.tolist() == [-5.0, -4.0]
    assert main([str(d), "--out", str(tmp_path / "c.png")]) == 0
    assert "skipped a partial last row" in capsys.readouterr().err


def test_partial_header_only(tmp_path, capsys):
    d = tmp_path / "r"
    d.mkdir()
    (d / "metrics.csv").write_text("step,epis")
    assert read_curve(d).steps.size == 0
    assert main([str(d), "--out", str(tmp_path / "c.png")]) == 2
    assert "no finished episodes" in err_line(capsys)


@pytest.mark.parametrize(
    "body, match",
    [
        ("10,1,-5,10,-5,0.5\n10,1,-5,10,-5,0.5,10,1,-5,10,-5,0.5,1,2,3\n", "line 3: 15 fields"),
        ("10,1,-5,10,-5,0.5\n20,2,-5\n30,3,-5,10,-5,0.5\n", "line 3: 3 fields"),
        ("10,1,-5,10,abc,0.5\n", "line 2: mean_return_100 'abc' is not a number"),
        ("20,1,-5,10,-5,0.5\n10,2,-5,10,-5,0.5\n", "line 3: step 10 after 20"),
        (",1,-5,10,-5,0.5\n", "line 2: step nan is not a finite number"),
    ],
)
def test_damaged_rows_are_one_line_errors(tmp_path, capsys, body, match):
    d = tmp_path / "r"
    d.mkdir()
    (d / "metrics.csv").write_text(HEADER + body)
    assert main([str(d), "--out", str(tmp_path / "c.png")]) == 2
    assert match in err_line(capsys)
    assert tree(tmp_path) == ["r", "r/metrics.csv"]


def test_missing_column(tmp_path, capsys):
    d = tmp_path / "r"
    d.mkdir()
    (d / "metrics.csv").write_text("step,mean_return_100\n1,2\n")
    assert main([str(d)]) == 2
    assert "has no return column (header: step,mean_return_100)" in err_line(capsys)


# --- --metric (issue 24: PSADPG's entropy diagnostics) --------------------------------------


def test_metric_draws_any_column_leaving_out_empty_cells(tmp_path, figures, capsys):
    d = tmp_path / "psadpg-Acrobot-v1-seed0"
    d.mkdir()
    rows = "10,1,-5,10,-5,,\n20,2,-5,10,-5,1.0,0.5\n30,3,-5,10,-5,0.5,0.25\n"
    (d / "metrics.csv").write_text(HEADER.replace("loss", "entropy,max_prob_frac") + rows)
    assert main([str(d), "--metric", "entropy", "--out", str(tmp_path / "e.png")]) == 0
    (ax,) = figures[0].axes
    assert ax.lines[0].get_xdata().tolist() == [20, 30]
    assert ax.lines[0].get_ydata().tolist() == [1.0, 0.75]  # mean of the last 100 entropies
    assert ax.get_ylabel() == "mean entropy of the last 100 episodes"


def test_unknown_metric_names_the_columns(tmp_path, capsys):
    d = write_run(tmp_path / "r", [0, 1], [0, 0])
    assert main([str(d), "--metric", "entropy", "--out", str(tmp_path / "c.png")]) == 2
    assert err_line(capsys).endswith(
        "has no column 'entropy'; it has: step, episode, return, length, mean_return_100, loss"
    )
    assert not (tmp_path / "c.png").exists()


def test_metric_with_no_values_yet(tmp_path, capsys):
    d = tmp_path / "r"
    d.mkdir()
    (d / "metrics.csv").write_text(HEADER + "10,1,-5,10,-5,\n")
    assert main([str(d), "--metric", "loss", "--out", str(tmp_path / "c.png")]) == 2
    assert "no finished episodes with a loss" in err_line(capsys)


@pytest.mark.parametrize("kind", ["missing", "file", "no_metrics", "binary"])
def test_bad_run_directories(tmp_path, capsys, kind):
    d = tmp_path / "r"
    if kind == "file":
        d.write_text("x")
    elif kind == "no_metrics":
        d.mkdir()
    elif kind == "binary":
        d.mkdir()
        (d / "metrics.csv").write_bytes(b"\xff\xfe\x00garbage")
    before = tree(tmp_path)
    assert main([str(d), "--out", str(tmp_path / "c.png")]) == 2
    msg = err_line(capsys)
    assert {
        "missing": "no metrics.csv in {d}: no such run directory",
        "file": "no metrics.csv in {d}: it is a file, not a run directory",
        "no_metrics": "no metrics.csv",
        "binary": "cannot read",
    }[kind].format(d=d) in msg
    assert tree(tmp_path) == before


def test_batch_parent_directory_names_the_runs_inside(tmp_path, capsys):
    """Issue 23: given the folder of a batch, saei-plot names the seed directories to pass."""
    batch = tmp_path / "runs"
    seeds = [write_run(batch / f"psadpg-Acrobot-v1-seed{s}", [0, 1], [0, 0]) for s in range(2)]
    (batch / "notes").mkdir()
    assert main([str(batch), "--out", str(tmp_path / "c.png")]) == 2
    assert err_line(capsys).endswith(
        f"no metrics.csv in {batch}: it holds runs; pass them instead: {seeds[0]} {seeds[1]}"
    )
    assert not (tmp_path / "c.png").exists()


@pytest.mark.parametrize("where", ["run", "out", "out_dir"])
def test_name_too_long_is_one_line(tmp_path, capsys, where):
    """Issue 23 item 5: ENAMETOOLONG in a run directory or --out ends with one line, exit 2."""
    run = write_run(tmp_path / "run", [0, 10], [-5, -4])
    argv = {
        "run": [str(tmp_path / TOO_LONG), "--out", str(tmp_path / "c.png")],
        "out": [str(run), "--out", str(tmp_path / f"{TOO_LONG}.png")],
        "out_dir": [str(run), "--out", str(tmp_path / TOO_LONG / "c.png")],
    }[where]
    before = tree(tmp_path)
    assert main(argv) == 2
    assert "file name too long" in err_line(capsys)
    assert tree(tmp_path) == before


def test_a_long_but_valid_out_name_is_written(tmp_path, capsys):
    run = write_run(tmp_path / "run", [0, 10], [-5, -4])
    out = tmp_path / ("c" * 251 + ".png")  # 255 bytes: NAME_MAX on Linux file systems
    assert main([str(run), "--out", str(out)]) == 0
    assert out.is_file() and sorted(p.name for p in tmp_path.iterdir()) == [out.name, "run"]


# --- --out (items 5 and 10) -----------------------------------------------------------------


@pytest.fixture
def run(tmp_path):
    return write_run(tmp_path / "run", [0, 10], [-5, -4])


def test_out_without_suffix_gets_png_and_prints_it(tmp_path, run, capsys):
    assert main([str(run), "--out", str(tmp_path / "noext")]) == 0
    assert capsys.readouterr().out.startswith(f"wrote {tmp_path / 'noext.png'}: ")
    assert (tmp_path / "noext.png").read_bytes()[:4] == b"\x89PNG"
    assert not (tmp_path / "noext").exists()


def test_out_existing_directory_writes_into_it(tmp_path, run, capsys):
    (tmp_path / "figs").mkdir()
    assert main([str(run), "--out", str(tmp_path / "figs")]) == 0
    written = tmp_path / "figs" / "learning_curves.png"
    assert capsys.readouterr().out.startswith(f"wrote {written}: ")
    assert written.is_file() and not (tmp_path / "figs.png").exists()


def test_out_other_formats(tmp_path, run):
    assert main([str(run), "--out", str(tmp_path / "c.pdf")]) == 0
    assert (tmp_path / "c.pdf").read_bytes()[:4] == b"%PDF"
    assert main([str(run), "--out", str(tmp_path / "c.SVG")]) == 0
    assert b"<svg" in (tmp_path / "c.SVG").read_bytes()


def test_default_out(tmp_path, run, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main([str(run)]) == 0
    assert (tmp_path / "learning_curves.png").is_file()


def test_out_replaces_an_existing_figure(tmp_path, run):
    (tmp_path / "c.png").write_text("old")
    assert main([str(run), "--out", str(tmp_path / "c.png")]) == 0
    assert (tmp_path / "c.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(
    "out, match",
    [
        ("c.xyz", "unknown format 'xyz'"),
        ("run/metrics.csv", "unknown format 'csv'"),
        ("afile/sub.png", "afile: not a directory"),
        ("afile/a/b/sub.png", "afile/a/b: not a directory"),
        ("missing/dir/c.png", "missing/dir: no such file or directory"),
        ("adir", "adir.png: it is a directory"),  # .png added, and that is a directory
    ],
)
def test_bad_out(tmp_path, run, capsys, out, match):
    (tmp_path / "afile").write_text("keep")
    (tmp_path / "adir.png").mkdir()
    before = tree(tmp_path)
    assert main([str(run), "--out", str(tmp_path / out)]) == 2
    assert match in err_line(capsys)
    assert tree(tmp_path) == before


def test_out_read_only_location(tmp_path, run, capsys, monkeypatch):
    """Tests run as root (which ignores permission bits): simulate with os.access / statvfs."""
    d = tmp_path / "ro"
    d.mkdir()
    real = os.access
    monkeypatch.setattr(
        os, "access", lambda p, m: False if Path(p) == d and m & os.W_OK else real(p, m)
    )
    assert main([str(run), "--out", str(d / "c.png")]) == 2
    assert "ro: permission denied" in err_line(capsys)
    monkeypatch.setattr(os, "access", real)

    real_statvfs = os.statvfs

    class RO:
        f_flag = os.ST_RDONLY

    monkeypatch.setattr(os, "statvfs", lambda p: RO() if Path(p) == d else real_statvfs(p))
    assert main([str(run), "--out", str(d)]) == 2
    assert "read-only file system" in err_line(capsys)
    assert tree(d) == []


@pytest.mark.parametrize("where", ["savefig", "replace"])
def test_write_failure_leaves_nothing(tmp_path, run, capsys, monkeypatch, where):
    (tmp_path / "c.png").write_text("old")

    def fail(*a, **kw):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))

    if where == "savefig":
        monkeypatch.setattr(Figure, "savefig", fail)
    else:
        monkeypatch.setattr(os, "replace", fail)
    assert main([str(run), "--out", str(tmp_path / "c.png")]) == 2
    msg = err_line(capsys)
    assert "cannot write" in msg and "read-only file system" in msg
    assert (tmp_path / "c.png").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.png", "run"]


def test_resolve_out_creates_nothing(tmp_path):
    assert resolve_out(tmp_path / "a") == tmp_path / "a.png"
    assert resolve_out(tmp_path / "a.b.pdf") == tmp_path / "a.b.pdf"
    assert tree(tmp_path) == []


# --- the command line ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "argv, match",
    [
        ([], "the following arguments are required: dirs"),
        (["r", "--bogus"], "unrecognized arguments: --bogus"),
        (["r", "--band", "iqr"], "invalid choice: 'iqr'"),
        (["r", "--out"], "expected one argument"),
    ],
)
def test_usage_errors_are_one_line(tmp_path, capsys, monkeypatch, argv, match):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and match in err_line_of(captured.err)
    assert tree(tmp_path) == []


def err_line_of(err: str) -> str:
    assert err.startswith("saei-plot: error: ")
    return err


def test_help(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert "--band" in out and "--out" in out and "--metric" in out and "--labels" in out


def test_plot_runs_contract(tmp_path, run):
    """The training CLI calls plot_runs([out], path, title=out.name) and catches ValueError."""
    path = run / "learning_curve.png"
    assert plot_runs([run], path, title=run.name) == {"PSADPG (concat critic), Acrobot-v1": 1}
    assert path.is_file()
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match="no metrics.csv"):
        plot_runs([empty], empty / "learning_curve.png", title="empty")
    with pytest.raises(PlotError, match="unknown band"):
        plot_runs([run], path, band="iqr")  # type: ignore[arg-type]
    assert not (empty / "learning_curve.png").exists()
