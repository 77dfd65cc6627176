"""benchmarks/published_minatar.py reads a curve's values off a matplotlib panel."""

import doctest
import io

import numpy as np
import pytest

from tests.helpers import load_benchmark

published = load_benchmark("published_minatar")


def _panel(curves, y_ticks, dpi=150):
    """Pixels of one matplotlib panel in MinAtar's style: x 0..5M, the given y ticks."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4, 3), dpi=dpi)
    x = np.linspace(0, 5e6, 501)
    for colour, f, width in curves:
        ax.plot(x, f(x), color=np.array(colour) / 255, linewidth=width)
    ax.set_xlim(0, 5e6)
    ax.set_xticks(published.X_TICKS)
    ax.set_ylim(y_ticks[0] - 1, y_ticks[-1] + 1)
    ax.set_yticks(y_ticks)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    from PIL import Image

    return np.asarray(Image.open(buf).convert("RGB"))


def test_read_curve_recovers_a_drawn_line_to_a_tenth():
    rgb = _panel([(published.DQN_BLUE, lambda x: 2 + 3 * x / 1e6, 1.5)], (0, 5, 10, 15, 20))
    frames = [100_000, 1_000_000, 2_500_000, 4_000_000]
    values = published.read_curve(rgb, (0, 5, 10, 15, 20), frames)
    assert values == pytest.approx([2 + 3 * f / 1e6 for f in frames], abs=0.1)


def test_read_curve_ignores_other_colours_and_says_none_where_the_curve_is_covered():
    green = (2, 158, 115)  # AC(0.8) in MinAtar's image, drawn after (above) DQN
    rgb = _panel(
        [
            (published.DQN_BLUE, lambda x: 0 * x + 10, 1.5),
            (green, lambda x: np.where(x < 2e6, 10, 30), 3),  # wider: it covers DQN's line
        ],
        (0, 10, 20, 30, 40),
    )
    near, covered = published.read_curve(rgb, (0, 10, 20, 30, 40), [3_000_000, 1_000_000])
    assert near == pytest.approx(10, abs=0.15)  # the green curve at 30 is not read
    assert covered is None


def test_read_curve_says_when_the_tick_labels_do_not_match_the_marks():
    rgb = _panel([(published.DQN_BLUE, lambda x: 0 * x + 1, 1.5)], (0, 5, 10))
    with pytest.raises(ValueError, match=r"found 3 y tick marks, expected 2 \(\[0, 5\]\)"):
        published.read_curve(rgb, (0, 5), [100_000])
    with pytest.raises(ValueError, match="frame 6000000 lies outside the x axis 0..5000000"):
        published.read_curve(rgb, (0, 5, 10), [6_000_000])


def test_read_published_refuses_an_image_of_another_size(tmp_path):
    from PIL import Image

    path = tmp_path / "small.gif"
    Image.new("RGB", (300, 200), "white").save(path)
    with pytest.raises(ValueError, match=r"small.gif is 300x200; PANELS are for 3038x1629"):
        published.read_published(path, [100_000])


def test_the_docstring_example_runs():
    assert doctest.testmod(published).failed == 0
