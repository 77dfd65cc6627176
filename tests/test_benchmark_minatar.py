"""The pure parts of benchmarks/learning_minatar.py that its reported figures rest on."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "learning_minatar.py"
_SPEC = importlib.util.spec_from_file_location("learning_minatar", _PATH)
assert _SPEC is not None and _SPEC.loader is not None
bench = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(bench)


def test_running_mean_covers_the_last_window_of_episodes_ended_by_each_frame():
    steps = np.arange(1, 201) * 10  # an episode ends every 10 frames
    returns = np.arange(200, dtype=float)
    out = bench.running_mean_at(steps, returns, np.array([5, 10, 1000, 2000]))
    assert np.isnan(out[0])  # no episode has ended by frame 5
    assert out[1] == 0.0
    assert out[2] == pytest.approx(np.mean(returns[:100]))
    assert out[3] == pytest.approx(np.mean(returns[100:200]))


def test_max_drop_is_the_largest_fall_below_the_running_peak():
    assert bench.max_drop(np.array([0.0, 1, 3, 2, 4, 1, 5])) == 3.0
    assert bench.max_drop(np.array([np.nan, 1.0, 2.0])) == 0.0
    assert np.isnan(bench.max_drop(np.array([np.nan])))


def _row(final, drop, budget=100_000):
    return {"budget": budget, "final": final, "drop": drop, "spread": float(np.std(final))}


def test_claims_are_judged_on_the_numbers_and_name_the_budget():
    near = {
        ("Breakout", "psadpg"): _row([3.0, 3.05], [0.1, 0.1]),
        ("Breakout", "dqn"): _row([3.5, 3.6], [0.3, 0.3]),
    }
    stable, almost = bench.claims(near, 500_000)
    assert 'more stable than DQN"**: holds at this budget (100000 frames of 500000)' in stable
    assert 'almost achieves the result of DQN"** ' in almost and ": holds at this budget" in almost
    far = {
        ("Breakout", "psadpg"): _row([0.0, 2.0], [0.5, 0.6], budget=500_000),
        ("Breakout", "dqn"): _row([3.5, 3.6], [0.3, 0.3], budget=500_000),
    }
    stable, almost = bench.claims(far, 500_000)
    assert ": fails at the full budget" in stable and ": fails at the full budget" in almost
    assert "unclear" in bench.claims({}, 500_000)[0]


def test_record_timing_appends_one_entry_per_part(tmp_path):
    path = tmp_path / "timings.json"
    bench.record_timing(path, "dqn Breakout", 1.5)
    bench.record_timing(path, "psadpg Breakout", 2.5)
    assert json.loads(path.read_text()) == [{"dqn Breakout": 1.5}, {"psadpg Breakout": 2.5}]
    assert [p.name for p in tmp_path.iterdir()] == ["timings.json"]


def test_sb3_dqn_epsilon_follows_minatar_frames_whatever_the_learn_call():
    assert bench._epsilon_at(1.0, 500_000) == 1.0  # frame 0
    assert bench._epsilon_at(0.5, 100_000) == pytest.approx(0.55)  # frame 50000
    assert bench._epsilon_at(0.8, 500_000) == pytest.approx(0.1)  # frame 100000: anneal done
    assert bench._epsilon_at(0.0, 500_000) == pytest.approx(0.1)
