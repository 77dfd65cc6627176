"""Claiming run directories for ``saei-train``: one run at a time, checked before anything is built.

The lock is :func:`fcntl.flock` on ``DIR/.saei.lock`` (with the holder's pid), which the kernel
drops however the process ends (``kill -9`` included). ``--overwrite`` removes :data:`RUN_FILES`.
"""

import contextlib
import fcntl
import itertools
import os
import shutil
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Literal, get_args

__all__ = ["MODES", "RUN_FILES", "Mode", "RunDirClaim", "RunDirError", "RunDirLocked"]
__all__ += ["claim_run_dir", "claim_run_dirs", "os_error_reason", "unwritable_reason"]

Mode = Literal["fresh", "resume", "overwrite"]
MODES: tuple[Mode, ...] = get_args(Mode)
LOCK_NAME = ".saei.lock"
CHECKPOINTS = ("checkpoint.pt", "checkpoint.pt.new")  # committed, and written but not yet renamed
RUN_FILES: tuple[str, ...] = ("metrics.csv", "summary.json", "learning_curve.png", "tensorboard")
RUN_FILES += ("eval_*.json", *CHECKPOINTS, *(name + ".tmp" for name in CHECKPOINTS))


class RunDirError(ValueError):
    """A run directory cannot be claimed; the message is one line naming the problem."""


class RunDirLocked(RunDirError):
    """Another run (or an earlier claim of this process) holds the directory."""


def os_error_reason(exc: BaseException) -> str:
    """A short reason for ``exc``: the system's words for an ``OSError``, else its first line.

    Example:
        >>> os_error_reason(OSError(36, "File name too long")), os_error_reason(ValueError("a\\nb"))
        ('file name too long', 'a')
    """
    if isinstance(exc, OSError) and exc.errno:
        text = exc.strerror or os.strerror(exc.errno)
        return text[:1].lower() + text[1:]
    return next(iter(str(exc).strip().splitlines()), type(exc).__name__)


def unwritable_reason(path: Path) -> str | None:
    """Why no file can be created in directory ``path``, or None if one can.

    Example:
        >>> unwritable_reason(Path("/no/such"))
        'no such file or directory'
    """
    try:
        if os.statvfs(path).f_flag & os.ST_RDONLY:
            return "read-only file system"
    except OSError as exc:
        return os_error_reason(exc)
    return None if os.access(path, os.W_OK | os.X_OK) else "permission denied"


def _names(paths: Iterable[Path]) -> str:
    return ", ".join(p.name + "/" * p.is_dir() for p in paths)


def _lock(path: Path) -> int:
    lock = path / LOCK_NAME
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            if os.fstat(fd).st_nlink:  # else its last holder unlinked it on release: open again
                os.ftruncate(fd, 0)
                os.write(fd, f"{os.getpid()}\n".encode())
                return fd
        except BlockingIOError:
            os.close(fd)
            pid = ""  # while the holder writes it
            with contextlib.suppress(OSError):
                pid = lock.read_text().strip()
            if pid == str(os.getpid()):
                raise RunDirLocked(f"{path} is already claimed by this process") from None
            raise RunDirLocked(
                f"{path} is in use by another run{f' (pid {pid})' if pid else ''}; its lock goes "
                "away when that process ends: wait for it, or choose another --out"
            ) from None
        except BaseException:
            os.close(fd)
            raise
        os.close(fd)


def _unlock(path: Path, fd: int) -> None:
    with contextlib.suppress(OSError):  # remove the file unless another run replaced it meanwhile
        if os.path.samestat(os.fstat(fd), os.stat(path / LOCK_NAME)):
            os.unlink(path / LOCK_NAME)
    os.close(fd)


def _remove_empty(dirs: list[Path]) -> None:
    for d in dirs:  # innermost first; one that is not empty keeps those above it too
        with contextlib.suppress(OSError):
            d.rmdir()


class RunDirClaim(contextlib.ExitStack):
    """Run directories held until :meth:`release`: an ExitStack of unlock, remove what was made."""

    def __init__(self) -> None:
        super().__init__()
        self._to_clear: list[Path] = []

    def _take(self, path: Path, mode: Mode) -> None:
        if path.exists() and not path.is_dir():
            raise RunDirError(f"{path} is a file, not a run directory; choose another --out")
        if mode == "resume" and not path.is_dir():
            raise RunDirError(f"no run to resume at {path} (no such directory)")
        missing = itertools.takewhile(lambda p: not os.path.lexists(p), [path, *path.parents])
        self.callback(_remove_empty, list(missing))
        try:
            path.mkdir(parents=True, exist_ok=True)
        except NotADirectoryError:
            file = next(p for p in path.parents if p.exists() and not p.is_dir())
            raise RunDirError(f"cannot create {path}: {file} is a file, not a directory") from None
        if why := unwritable_reason(path):
            raise RunDirError(f"cannot write to {path}: {why}")
        self.callback(_unlock, path, _lock(path))
        found = [p for p in sorted(path.iterdir()) if any(map(p.match, RUN_FILES))]
        if mode == "fresh" and found:
            raise RunDirError(
                f"{path} already holds a run ({_names(found)}); pass --resume to continue it, "
                "--overwrite to start it again, or choose another --out"
            )
        if mode == "resume" and (path / CHECKPOINTS[0]).is_dir():
            raise RunDirError(f"cannot resume {path}: its checkpoint.pt is a directory, not a file")
        if mode == "resume" and not any((path / name).exists() for name in CHECKPOINTS):
            raise RunDirError(
                f"{path} holds a run that stopped before its first checkpoint ({_names(found)}, "
                "no checkpoint.pt): nothing to resume; pass --overwrite to start it again"
                if found
                else f"no run to resume in {path} (no checkpoint.pt)"
            )
        self._to_clear += found if mode == "overwrite" else []

    def clear(self) -> list[Path]:
        """Mode ``"overwrite"``: remove the run's own files found when claimed; returns them."""
        removed, self._to_clear = self._to_clear, []
        for run, files in itertools.groupby(removed, key=lambda p: p.parent):
            print(f"saei-train: note: overwriting {run}: removing {_names(files)}", file=sys.stderr)
        for p in removed:
            try:
                (shutil.rmtree if p.is_dir() and not p.is_symlink() else os.unlink)(p)
            except OSError as exc:
                raise RunDirError(f"cannot remove {p}: {os_error_reason(exc)}") from None
        return removed

    release = contextlib.ExitStack.close
    """Unlock every directory, and remove the directories this claim created if empty."""


def claim_run_dirs(
    paths: Iterable[str | os.PathLike[str]], mode: Mode = "fresh", *, clear_now: bool = False
) -> RunDirClaim:
    """Claim run directories ``paths`` (one per seed) for a run, before it is built: all, or none.

    ``"fresh"`` needs none of :data:`RUN_FILES` there, ``"resume"`` a ``checkpoint.pt``,
    ``"overwrite"`` removes them on :meth:`RunDirClaim.clear` (at once with ``clear_now``).
    A refusal undoes the claim and raises a one-line :class:`RunDirError` (or RunDirLocked).

    Example:
        >>> import tempfile
        >>> d = Path(tempfile.mkdtemp()) / "runs" / "seed0"
        >>> with claim_run_dirs([d], "fresh"):
        ...     _ = (d / "metrics.csv").write_text("step\\n")
        >>> with claim_run_dirs([d], "overwrite") as claim:
        ...     [p.name for p in claim.clear()], [p.name for p in d.iterdir()]
        (['metrics.csv'], ['.saei.lock'])
    """
    if mode not in MODES:
        raise RunDirError(f"unknown run directory mode {mode!r}; expected one of {MODES}")
    claim = RunDirClaim()
    try:
        for path in map(Path, paths):
            try:
                claim._take(path, mode)
            except OSError as exc:
                raise RunDirError(f"cannot use {path}: {os_error_reason(exc)}") from None
        if clear_now:
            claim.clear()
    except BaseException:
        claim.release()
        raise
    return claim


def claim_run_dir(path: str | os.PathLike[str], mode: Mode = "fresh", **kw: bool) -> RunDirClaim:
    """:func:`claim_run_dirs` for one directory."""
    return claim_run_dirs([path], mode, **kw)
