"""agents.metrics: the metrics.csv writer holds no file open; the one reader and running mean."""

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from agents.metrics import MetricsError, MetricsLog, read_curve, running_mean


def test_many_seeds_fit_in_a_small_fd_limit(tmp_path):
    """Issue 23: 500 logs under ``ulimit -n 64`` all write their rows (no EMFILE)."""
    script = textwrap.dedent(
        f"""
        import resource
        from pathlib import Path
        from agents.metrics import MetricsLog

        resource.setrlimit(resource.RLIMIT_NOFILE, (64, 64))
        root = Path({str(tmp_path)!r})
        for k in range(500):
            (root / f"r{{k}}").mkdir()
        logs = [MetricsLog(root / f"r{{k}}" / "metrics.csv") for k in range(500)]
        for step in (10, 20):
            for k, log in enumerate(logs):
                log.episode(step, step // 10, float(k), 10, float(k), 0.5, None, None)
        for log in logs:
            log.sync()
        for log in logs:
            log.close()
        """
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    for k in (0, 499):
        curve = read_curve(tmp_path / f"r{k}")
        assert curve.steps.tolist() == [10.0, 20.0] and curve.returns.tolist() == [k, k]


def test_returns_stay_exact_and_the_diagnostics_keep_six_digits(tmp_path):
    """The report reads returns exactly; epsilon, losses and extras are rounded to 6 digits."""
    log = MetricsLog(tmp_path / "metrics.csv", extra_fields=("policy_entropy",))
    log.episode(10, 1, 1 / 3, 10, 2 / 3, 0.5701689999999999, 0.04011750810697893, -4.35, [1e-9])
    row = (tmp_path / "metrics.csv").read_text().splitlines()[1]
    assert row == f"10,1,{1 / 3!r},10,{2 / 3!r},0.570169,0.0401175,-4.35,1e-09"


def test_resume_truncates_rows_after_the_checkpoint(tmp_path):
    """sync() is the byte length a resumed log truncates to: later rows are gone, none doubled."""
    path = tmp_path / "metrics.csv"
    log = MetricsLog(path)
    log.episode(10, 1, 1.0, 10, 1.0, 0.9, None, None)
    mark = log.sync()
    assert mark == path.stat().st_size
    log.episode(20, 2, 2.0, 10, 1.5, 0.8, 0.25, None)  # written after the checkpoint
    log.close()
    resumed = MetricsLog(path, mark)
    resumed.episode(20, 2, 3.0, 10, 2.0, 0.8, 0.5, 0.125)
    resumed.close()
    curve = read_curve(tmp_path)
    assert curve.returns.tolist() == [1.0, 3.0]
    assert curve.columns["actor_loss"].tolist() == pytest.approx([np.nan, 0.125], nan_ok=True)


def test_read_curve_keeps_every_column(tmp_path):
    (tmp_path / "metrics.csv").write_text("step,return,entropy\n5,1,0.5\n9,2,\n")
    curve = read_curve(tmp_path)
    assert list(curve.columns) == ["step", "return", "entropy"]
    assert curve.columns["entropy"].tolist() == pytest.approx([0.5, np.nan], nan_ok=True)
    assert not curve.partial


@pytest.mark.parametrize(
    "text, match",
    [
        ("step,return,step\n1,2,3\n", "names a column twice"),
        ("step,return\n1,2\n1,x\n", "line 3: return 'x' is not a number"),
        ("step,loss\n1,2\n", "has no return column"),
    ],
)
def test_read_curve_damage_is_a_one_line_value_error(tmp_path, text, match):
    (tmp_path / "metrics.csv").write_text(text)
    with pytest.raises(MetricsError, match=match) as info:
        read_curve(tmp_path)
    assert isinstance(info.value, ValueError) and "\n" not in str(info.value)


def test_read_curve_of_a_missing_run(tmp_path):
    with pytest.raises(MetricsError, match="no such run directory"):
        read_curve(tmp_path / "nothing")


def test_running_mean():
    values = np.arange(1.0, 301.0)
    means = running_mean(values)
    assert means[0] == 1.0 and means[99] == 50.5 and means[-1] == np.mean(values[-100:])
    assert running_mean([]).shape == (0,)
    with pytest.raises(ValueError, match="window must be at least 1, got 0"):
        running_mean(values, window=0)
