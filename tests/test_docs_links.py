"""Every relative link in the README and docs/ reaches a file, and its #anchor a heading there."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"\]\(([^)\s]+)\)")
FENCE = re.compile(r"^\s*(```|~~~)")


def slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation but ``-`` and ``_`` dropped.

    >>> slug("Throughput: env steps/s while training on Acrobot-v1")
    'throughput-env-stepss-while-training-on-acrobot-v1'
    >>> slug("Policies made for the simplex (`saei.integrations.sb3_simplex`)")
    'policies-made-for-the-simplex-saeiintegrationssb3_simplex'
    """
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def prose(page: Path) -> list[str]:
    """The page's lines outside fenced code blocks."""
    lines, fenced = [], False
    for line in page.read_text(encoding="utf-8").splitlines():
        if FENCE.match(line):
            fenced = not fenced
        elif not fenced:
            lines.append(line)
    return lines


def anchors(page: Path) -> set[str]:
    """The anchors of the page's headings, with GitHub's ``-1``, ``-2`` for repeats."""
    seen: dict[str, int] = {}
    for line in prose(page):
        if m := re.match(r"#{1,6}\s+(.*?)\s*#*\s*$", line):
            base = slug(m[1])
            count = seen.get(base, 0)
            seen[base] = count + 1
            if count:
                seen[f"{base}-{count}"] = 1
    return set(seen)


def links(page: Path) -> list[str]:
    """The page's relative link targets (web and mail links left out)."""
    targets = [t for line in prose(page) for t in LINK.findall(line)]
    return [t for t in targets if not re.match(r"[a-z]+:", t)]


def test_repeated_headings_get_numbered_anchors_and_code_is_skipped(tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    text = "# Setup\n## Setup\n```\n# not a heading [x](gone.md)\n```\n[y](page.md#setup-1)\n"
    page.write_text(text)
    assert anchors(page) == {"setup", "setup-1"}
    assert links(page) == ["page.md#setup-1"]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_relative_link_reaches_its_file_and_heading(page: Path) -> None:
    broken = []
    for target in links(page):
        path, _, anchor = target.partition("#")
        file = (page.parent / path).resolve() if path else page
        if not file.exists():
            broken.append(f"{target}: no file {file.relative_to(ROOT)}")
        elif anchor and file.suffix == ".md" and anchor not in anchors(file):
            broken.append(f"{target}: no heading with that anchor in {file.name}")
    assert not broken, f"{page.name}: " + "; ".join(broken)
