"""A batch's checkpoints advance together: a crash or a failed write never leaves seeds apart."""

import errno
import itertools
import os
import shutil
from pathlib import Path

import pytest

from agents import train as train_cli
from agents.checkpoint import PENDING, load_checkpoint
from agents.config import make_config
from agents.loop import Trainer
from agents.rundir import RunDirError

TINY = {
    "env_id": "CartPole-v1",
    "learning_starts": 10,
    "checkpoint_every": 20,
    "eps_steps": 30,
    "target_update": 10,
    "hidden": 16,
    "batch_size": 8,
    "buffer_size": 100,
}
pytestmark = pytest.mark.slow  # every test here trains, many times over


class Crash(BaseException):
    """The process dies here: none of its error handling runs."""


def _crash_at(monkeypatch, n):
    """The ``n``-th file operation (``os.replace`` or ``os.fsync``) from now on crashes.

    ``fsync`` itself is skipped: what is tested is a process that dies, not the disk.
    """
    count, replace = itertools.count(), os.replace

    def crashing_replace(*args, **kwargs):
        if next(count) == n:
            raise Crash
        replace(*args, **kwargs)

    def crashing_fsync(fd):
        if next(count) == n:
            raise Crash

    monkeypatch.setattr(os, "replace", crashing_replace)
    monkeypatch.setattr(os, "fsync", crashing_fsync)


def _rows(run):
    return Path(run, "metrics.csv").read_text().splitlines()


def _names(run):
    return sorted(p.name for p in Path(run).iterdir())


def _fresh(dirs, total_steps):
    cfg = make_config("dqn", **{**TINY, "total_steps": total_steps})
    return Trainer("dqn", cfg, dirs, seeds=[0, 1], progress=False).run()


def _resume(dirs, total_steps):
    return Trainer("dqn", None, dirs, resume=True, total_steps=total_steps, progress=False).run()


def _spans(summary):
    return [(s["from_step"], s["to_step"]) for s in summary["segments"]]


def test_a_crash_at_any_moment_after_the_first_checkpoint_leaves_a_batch_that_resumes(
    tmp_path, monkeypatch
):
    start = [tmp_path / "start" / f"seed{s}" for s in (0, 1)]
    _fresh(start, total_steps=20)  # the batch's last good checkpoints, at step 20
    ref = [tmp_path / "ref" / d.name for d in start]
    shutil.copytree(start[0].parent, ref[0].parent)
    _resume(ref, total_steps=40)  # saves at 40, then the summaries
    for n in itertools.count():
        dirs = [tmp_path / f"crash{n}" / d.name for d in start]
        shutil.copytree(start[0].parent, dirs[0].parent)
        with monkeypatch.context() as m:
            _crash_at(m, n)
            try:
                _resume(dirs, total_steps=40)
            except Crash:
                pass
            else:
                break  # n is past the last file operation: the run finished
        summaries = _resume(dirs, total_steps=40)
        assert [s["total_steps"] for s in summaries] == [40, 40], n
        # both seeds went on from the same step, with the rows of the step they went on from
        assert _spans(summaries[0]) == _spans(summaries[1]), n
        for d, r in zip(dirs, ref, strict=True):
            assert _rows(d) == _rows(r), n
            assert _names(d) == _names(r), n  # nothing left over from the crashed save
    assert n >= 10  # the save's writes, its commit and the summaries were each hit


def _first_save_crashes(tmp_path, monkeypatch):
    """(dirs, committed) after a crash at each file operation of a fresh batch's first save.

    ``committed``: every seed has its first checkpoint, written in full (its
    ``checkpoint.pt``, or its ``PENDING`` file not yet renamed). Ends once
    every seed has its ``checkpoint.pt``.
    """
    for n in itertools.count():
        dirs = [tmp_path / f"crash{n}" / f"seed{s}" for s in (0, 1)]
        with monkeypatch.context() as m:
            _crash_at(m, n)
            with pytest.raises(Crash):
                _fresh(dirs, total_steps=40)
        if all((d / "checkpoint.pt").exists() for d in dirs):
            return
        yield dirs, all((d / "checkpoint.pt").exists() or (d / PENDING).exists() for d in dirs)


def test_a_crash_before_the_first_checkpoints_are_written_leaves_nothing_to_resume(
    tmp_path, monkeypatch
):
    cfg = make_config("dqn", **{**TINY, "total_steps": 40})
    tried = 0
    for dirs, committed in _first_save_crashes(tmp_path, monkeypatch):
        if committed:
            continue
        with pytest.raises(RunDirError, match="stopped before its first checkpoint.*--overwrite"):
            _resume(dirs, total_steps=40)
        (summary, _) = Trainer("dqn", cfg, dirs, [0, 1], overwrite=True, progress=False).run()
        assert summary["total_steps"] == 40
        tried += 1
    assert tried >= 4  # each seed's metrics and new checkpoint were hit


def test_a_crash_while_the_first_checkpoints_are_committed_leaves_a_batch_that_resumes(
    tmp_path, monkeypatch
):
    ref = [tmp_path / "ref" / f"seed{s}" for s in (0, 1)]
    _fresh(ref, total_steps=40)
    tried = 0
    for dirs, committed in _first_save_crashes(tmp_path, monkeypatch):
        if not committed:
            continue
        _resume(dirs, total_steps=40)
        for d, r in zip(dirs, ref, strict=True):
            assert _rows(d) == _rows(r)
        tried += 1
    assert tried >= 1


def _refuse(what, code):
    """``os.fsync`` or ``os.replace`` failing with ``code`` (``commit``: onto checkpoint.pt)."""
    replace = os.replace

    def refuse(*args, **kwargs):
        if what != "commit" or Path(args[1]).name == "checkpoint.pt":
            raise OSError(code, os.strerror(code))
        return replace(*args, **kwargs)

    return refuse


@pytest.mark.parametrize(
    ("what", "code", "reason"),
    [
        ("fsync", errno.ENOSPC, "no space left on device"),
        ("replace", errno.EPERM, "operation not permitted"),
        ("commit", errno.EPERM, "operation not permitted"),
    ],
)
def test_a_failed_save_is_one_line_and_the_batch_resumes(
    tmp_path, capsys, monkeypatch, what, code, reason
):
    def argv(out, steps, *extra):
        common = ["dqn", "--env", "CartPole-v1", "--seeds", "0", "1", "--out", str(out)]
        return [*common, "--total-steps", str(steps), "--no-progress", *extra]

    flags = [f"--{k.replace('_', '-')}={v}" for k, v in TINY.items() if k != "env_id"]
    ref, out = tmp_path / "ref", tmp_path / "out"
    for d in (ref, out):
        assert train_cli.main(argv(d, 20, *flags)) == 0
    assert train_cli.main(argv(ref, 60, "--resume")) == 0
    runs = [out / f"dqn-CartPole-v1-seed{s}" for s in (0, 1)]
    saved = [(d / "checkpoint.pt").read_bytes() for d in runs]
    capsys.readouterr()
    with monkeypatch.context() as m:
        m.setattr(os, "fsync" if what == "fsync" else "replace", _refuse(what, code))
        assert train_cli.main(argv(out, 60, "--resume")) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("saei-train: error: cannot ") and reason in err, err
    assert str(runs[0] / "checkpoint.pt") in err, err
    assert [(d / "checkpoint.pt").read_bytes() for d in runs] == saved  # the last good ones
    assert train_cli.main(argv(out, 60, "--resume")) == 0
    for d in runs:
        assert load_checkpoint(d / "checkpoint.pt")["loop"]["step"] == 60
        assert _rows(d) == _rows(ref / d.name)
