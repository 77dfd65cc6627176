"""Read MinAtar's published DQN curves (``img/learning_curves.gif``) at given frame counts.

Each panel's frame is found from its spines, pixels map to values by a linear fit of the
tick marks to their labels (:data:`PANELS`), and the value at a frame is the median height
of the curve colour's pixels in the 3-pixel column there (``None`` where another curve
covers it). The image, at the commit docs/minatar.md cites::

    curl -LO https://raw.githubusercontent.com/kenjyoung/MinAtar/4241f24685622cfb52f843cab9bbcf385a53484a/img/learning_curves.gif
    python benchmarks/published_minatar.py learning_curves.gif --frames 100000 300000 500000
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

DQN_BLUE = (1, 115, 178)  # MinAtar's DQN colour (a palette entry, exact in the GIF)
#: Pixels within this RGB distance of a colour are that colour: the curve's anti-aliased edge
#: (44, 116, 179) is in, the AC(0.8) green (2, 158, 115), 76 away, and the seed band are out.
COLOUR_TOLERANCE = 50.0
DARK = 60  # pixels darker in every channel are spines or tick marks
X_TICKS = tuple(m * 1_000_000 for m in range(6))  # of every panel, in frames


#: The panels of ``img/learning_curves.gif`` at commit 4241f24 (3038 x 1629 pixels): a box
#: ``(left, top, right, bottom)`` holding one axes frame and its tick marks, no other frame,
#: and the y tick labels, bottom to top.
PANELS: dict[str, tuple[tuple[int, int, int, int], tuple[float, ...]]] = {
    "Seaquest": ((520, 120, 1400, 720), (0, 5, 10, 15, 20)),
    "Breakout": ((1420, 120, 2300, 720), (0, 5, 10, 15)),
    "Asterix": ((40, 900, 850, 1500), (0, 5, 10, 15, 20)),
    "Freeway": ((1100, 900, 1950, 1500), (0, 10, 20, 30, 40, 50)),
    "SpaceInvaders": ((2150, 900, 3030, 1500), (0, 50, 100, 150, 200)),
}


def _spines(dark: NDArray[np.bool_], axis: int) -> tuple[int, int]:
    """The first and last mostly dark column (axis 0) or row (axis 1): two spines."""
    counts = dark.sum(axis=axis)
    lines = np.flatnonzero(counts >= 0.8 * counts.max())
    return int(lines[0]), int(lines[-1])


def _tick_centres(marks: NDArray[np.bool_], lo: int, hi: int) -> list[float]:
    """Centres of the runs of True in ``marks[lo:hi]``, as positions in ``marks``."""
    inside = np.concatenate([[False], marks[lo:hi], [False]]).astype(np.int8)
    starts = np.flatnonzero(np.diff(inside) == 1)
    ends = np.flatnonzero(np.diff(inside) == -1)
    return [lo + (s + e - 1) / 2 for s, e in zip(starts, ends, strict=True)]


def _fit(pixels: Sequence[float], labels: Sequence[float], what: str) -> np.poly1d:
    if len(pixels) != len(labels):
        raise ValueError(
            f"found {len(pixels)} {what} tick marks, expected {len(labels)} "
            f"({list(labels)}): is the panel box right?"
        )
    return np.poly1d(np.polyfit(pixels, labels, 1))


def read_curve(
    rgb: NDArray[np.uint8],
    y_ticks: Sequence[float],
    frames: Sequence[int],
    colour: tuple[int, int, int] = DQN_BLUE,
    x_ticks: Sequence[float] = X_TICKS,
) -> list[float | None]:
    """The values at ``frames`` of the curve drawn in ``colour`` on one panel's pixels, its
    ticks labelled ``y_ticks`` (bottom to top) and ``x_ticks``; ``None`` where another curve
    lies on top. ValueError when the tick marks found differ from the labels, or a frame lies
    outside the x axis.

    Example:
        >>> rgb = np.full((60, 80, 3), 255, np.uint8)
        >>> rgb[10:51, 20], rgb[50, 20:71] = 0, 0                     # spines
        >>> rgb[10:51, 70], rgb[10, 20:71] = 0, 0
        >>> rgb[[10, 30, 50], 16:20] = 0                              # y ticks at 2, 1, 0
        >>> rgb[51:55, [20, 45, 70]] = 0                              # x ticks at 0, 1, 2
        >>> rgb[29:32, 21:70] = DQN_BLUE                              # a flat curve at 1
        >>> [round(v, 6) for v in read_curve(rgb, (0, 1, 2), [0.5, 1.5], x_ticks=(0, 1, 2))]
        [1.0, 1.0]
    """
    pixels = rgb.astype(np.int32)
    dark: NDArray[np.bool_] = np.asarray((pixels < DARK).all(axis=-1))
    left, right = _spines(dark, axis=0)
    top, bottom = _spines(dark, axis=1)
    y_marks = _tick_centres(dark[:, left - 2], top - 2, bottom + 3)[::-1]  # bottom to top
    y_at = _fit(y_marks, y_ticks, "y")
    x_of = _fit(x_ticks, _tick_centres(dark[bottom + 3], left - 2, right + 3), "x")
    near = np.linalg.norm(pixels - np.array(colour), axis=-1) < COLOUR_TOLERANCE
    values: list[float | None] = []
    for frame in frames:
        column = round(float(x_of(frame)))
        if not left < column < right:
            raise ValueError(f"frame {frame} lies outside the x axis {x_ticks[0]}..{x_ticks[-1]}")
        rows = np.flatnonzero(near[top + 1 : bottom, column - 1 : column + 2].any(axis=1))
        values.append(None if rows.size == 0 else float(y_at(top + 1 + np.median(rows))))
    return values


def read_published(path: Path, frames: Sequence[int]) -> dict[str, list[float | None]]:
    """MinAtar's published DQN return at ``frames`` for each game of :data:`PANELS`."""
    from PIL import Image

    with Image.open(path) as image:
        rgb = np.asarray(image.convert("RGB"))
    if rgb.shape[:2] != (1629, 3038):
        raise ValueError(f"{path} is {rgb.shape[1]}x{rgb.shape[0]}; PANELS are for 3038x1629")
    return {
        g: read_curve(rgb[t:b, le:r], ticks, frames) for g, ((le, t, r, b), ticks) in PANELS.items()
    }


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("image", type=Path, help="MinAtar's img/learning_curves.gif")
    parser.add_argument("--frames", type=int, nargs="+", default=[100_000, 300_000, 500_000])
    args = parser.parse_args(argv)
    table = read_published(args.image, args.frames)
    print("| game | " + " | ".join(f"DQN at {f / 1e6:g}M" for f in args.frames) + " |")
    print("|---|" + "---|" * len(args.frames))
    for game, values in table.items():
        cells = ("hidden" if v is None else f"{v:.2f}" for v in values)
        print(f"| {game} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
