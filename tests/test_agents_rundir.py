"""agents.rundir: one run per directory, what each mode accepts, one-line refusals."""

import errno
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from agents import train as train_cli
from agents.checkpoint import load_checkpoint
from agents.rundir import (
    RunDirError,
    RunDirLocked,
    claim_run_dir,
    claim_run_dirs,
    os_error_reason,
    unwritable_reason,
)

ROOT = Path(__file__).resolve().parents[1]
RUN_NAMES = [
    "metrics.csv",
    "summary.json",
    "checkpoint.pt",
    "checkpoint.pt.tmp",
    "checkpoint.pt.new",
]
RUN_NAMES += ["learning_curve.png", "eval_greedy.json", "eval_sample.json"]
OTHER_NAMES = ["notes.txt", "metrics.csv.bak", "eval.txt", "my_eval_greedy.json.orig"]
HOLD = """
import sys
from agents.rundir import claim_run_dir
claim = claim_run_dir(sys.argv[1], sys.argv[2])
print("claimed", flush=True)
sys.stdin.readline()
"""
CLAIM = """
import os, sys
from agents.rundir import RunDirError, claim_run_dir
if os.geteuid() == 0:  # root writes anywhere: claim as nobody
    os.setgid(65534)
    os.setuid(65534)
try:
    claim_run_dir(sys.argv[1], sys.argv[2]).release()
except RunDirError as exc:
    print(exc)
"""


def tree(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def fill(d: Path, names: list[str]) -> None:
    d.mkdir(parents=True, exist_ok=True)
    for name in names:
        (d / name).write_text("x")


def refusal(path, mode, match: str, error: type[RunDirError] = RunDirError) -> str:
    with pytest.raises(error) as info:
        claim_run_dir(path, mode)
    message = str(info.value)
    assert "\n" not in message and match in message, message
    return message


@pytest.fixture
def hold():
    """``hold(path, mode)``: another process that claims ``path`` and keeps it until killed."""
    procs: list[subprocess.Popen[str]] = []

    def start(path: Path, mode: str = "fresh") -> subprocess.Popen[str]:
        argv = [sys.executable, "-c", HOLD, str(path), mode]
        proc = subprocess.Popen(
            argv, cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
        )
        procs.append(proc)
        assert proc.stdout is not None and proc.stdout.readline().strip() == "claimed"
        return proc

    yield start
    for proc in procs:
        proc.kill()
        proc.wait()


# --- one run at a time ---------------------------------------------------------------------------


def test_a_directory_in_use_by_a_live_run_is_refused_naming_its_pid(tmp_path, hold):
    d = tmp_path / "run"
    holder = hold(d)
    for mode in ("fresh", "overwrite"):
        msg = refusal(d, mode, f"in use by another run (pid {holder.pid})", RunDirLocked)
        assert "goes away when that process ends" in msg
    holder.communicate("\n", timeout=30)  # the holder ends normally
    with claim_run_dir(d, "fresh"):
        pass


def test_the_cli_refuses_a_directory_in_use_with_one_line_and_exit_2(tmp_path, hold, capsys):
    d = tmp_path / "run"
    fill(d, ["checkpoint.pt", "metrics.csv"])
    holder = hold(d, "resume")
    argv = ["dqn", "--env", "CartPole-v1", "--total-steps", "300", "--no-progress", "--out", str(d)]
    for extra in ([], ["--overwrite"], ["--resume"]):
        assert train_cli.main([*argv, *extra]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and f"in use by another run (pid {holder.pid})" in err
    assert tree(d) == [".saei.lock", "checkpoint.pt", "metrics.csv"]
    assert (d / "metrics.csv").read_text() == "x"


def test_a_run_killed_with_sigkill_leaves_nothing_in_the_way(tmp_path, hold, capfd):
    d = tmp_path / "run"
    holder = hold(d)
    fill(d, ["checkpoint.pt", "metrics.csv"])
    holder.kill()
    assert holder.wait() == -9
    with claim_run_dir(d, "resume"):
        assert refusal(d, "resume", "already claimed by this process", RunDirLocked)
    assert capfd.readouterr().err == ""
    fresh = tmp_path / "fresh"
    holder = hold(fresh)
    holder.kill()
    holder.wait()
    with claim_run_dir(fresh, "fresh"):
        pass


@pytest.mark.slow
def test_the_cli_resumes_a_run_killed_with_sigkill(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["dqn", "--env", "CartPole-v1", "--no-progress", "--out", str(out)]
    flags = ["--learning-starts", "100", "--checkpoint-every", "100", "--total-steps", "1000000"]
    proc = subprocess.Popen([sys.executable, "-m", "agents.train", *argv, *flags], cwd=ROOT)
    deadline = time.monotonic() + 60
    while not (out / "checkpoint.pt").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.kill()
    assert proc.wait() == -9 and (out / "checkpoint.pt").exists()
    step = load_checkpoint(out / "checkpoint.pt")["loop"]["step"]
    assert train_cli.main([*argv, "--resume", "--total-steps", str(step + 100)]) == 0
    assert "lock" not in capsys.readouterr().err
    assert load_checkpoint(out / "checkpoint.pt")["loop"]["step"] == step + 100


# --- fresh, resume, overwrite --------------------------------------------------------------------


def test_fresh_creates_the_directory_and_release_removes_what_stayed_empty(tmp_path):
    with claim_run_dir(tmp_path / "a" / "b" / "c", "fresh"):
        assert (tmp_path / "a" / "b" / "c").is_dir()
    assert tree(tmp_path) == []
    with claim_run_dir(tmp_path / "a" / "b" / "c", "fresh"):
        (tmp_path / "a" / "b" / "c" / "metrics.csv").write_text("step\n")
    assert tree(tmp_path) == ["a", "a/b", "a/b/c", "a/b/c/metrics.csv"]


@pytest.mark.parametrize("name", [*RUN_NAMES, "tensorboard"])
def test_fresh_refuses_a_directory_holding_a_run(tmp_path, name):
    fill(tmp_path, OTHER_NAMES)
    (tmp_path / name).mkdir() if name == "tensorboard" else (tmp_path / name).write_text("x")
    msg = refusal(tmp_path, "fresh", "already holds a run")
    assert name in msg and "--resume" in msg and "--overwrite" in msg
    assert tree(tmp_path) == sorted([*OTHER_NAMES, name])


def test_fresh_takes_a_directory_of_other_files_and_keeps_them(tmp_path):
    fill(tmp_path, OTHER_NAMES)
    with claim_run_dir(tmp_path, "fresh"):
        pass
    assert tree(tmp_path) == sorted(OTHER_NAMES)


def test_overwrite_removes_only_the_runs_own_files_and_only_on_clear(tmp_path, capsys):
    fill(tmp_path, [*RUN_NAMES, *OTHER_NAMES])
    fill(tmp_path / "tensorboard", ["events.out"])
    (tmp_path / "elsewhere.png").write_text("keep me")
    (tmp_path / "learning_curve.png").unlink()
    (tmp_path / "learning_curve.png").symlink_to(tmp_path / "elsewhere.png")
    before = tree(tmp_path)
    with claim_run_dir(tmp_path, "overwrite") as claim:
        assert tree(tmp_path) == sorted([*before, ".saei.lock"])  # nothing removed yet
        claim.clear()
        assert "removing" in capsys.readouterr().err
    assert tree(tmp_path) == sorted([*OTHER_NAMES, "elsewhere.png"])
    assert (tmp_path / "elsewhere.png").read_text() == "keep me"


def test_overwrite_released_before_clear_removes_nothing(tmp_path):
    """A run whose env or agent fails to build loses nothing."""
    fill(tmp_path, RUN_NAMES)
    claim_run_dir(tmp_path, "overwrite").release()
    assert tree(tmp_path) == sorted(RUN_NAMES)


@pytest.mark.parametrize("checkpoint", ["checkpoint.pt", "checkpoint.pt.new"])
def test_resume_takes_a_directory_with_a_checkpoint_and_changes_nothing(tmp_path, checkpoint):
    """``checkpoint.pt.new`` alone: a batch killed while renaming its new checkpoints."""
    fill(tmp_path, [checkpoint, "metrics.csv", "notes.txt"])
    with claim_run_dir(tmp_path, "resume") as claim:
        assert claim.clear() == []
    assert tree(tmp_path) == sorted([checkpoint, "metrics.csv", "notes.txt"])


def test_resume_without_a_checkpoint_is_refused(tmp_path):
    refusal(tmp_path / "missing", "resume", "no run to resume at")
    refusal(tmp_path, "resume", "no run to resume in")
    fill(tmp_path, ["metrics.csv"])  # killed before its first checkpoint
    msg = refusal(tmp_path, "resume", "stopped before its first checkpoint")
    assert "--overwrite" in msg
    (tmp_path / "checkpoint.pt").mkdir()
    refusal(tmp_path, "resume", "checkpoint.pt is a directory")
    assert tree(tmp_path) == ["checkpoint.pt", "metrics.csv"]


# --- paths that cannot be run directories --------------------------------------------------------


@pytest.mark.parametrize("mode", ["fresh", "resume", "overwrite"])
@pytest.mark.parametrize(
    ("where", "match"),
    [
        ("file", "file is a file, not a run directory"),
        ("file/sub", "file is a file, not a directory"),
        ("file/a/b", "file is a file, not a directory"),
        ("x" * 300, "file name too long"),
        ("x" * 300 + "/run", "file name too long"),
        ("ok/" + "x" * 300, "file name too long"),
    ],
)
def test_a_path_that_cannot_be_a_run_directory_is_refused_creating_nothing(
    tmp_path, mode, where, match
):
    (tmp_path / "file").write_text("x")
    if mode == "resume" and where.startswith(("file/", "ok/")):
        match = "no run to resume"  # true: there is no such directory
    refusal(tmp_path / where, mode, match)
    assert tree(tmp_path) == ["file"]


@pytest.fixture
def read_only_dir():
    """A directory holding a checkpoint, that only root may write into."""
    base = Path(tempfile.mkdtemp())
    base.chmod(0o755)
    fill(base / "ro", ["checkpoint.pt"])
    (base / "ro").chmod(0o555)
    yield base / "ro"
    (base / "ro").chmod(0o755)
    shutil.rmtree(base)


@pytest.mark.parametrize(("sub", "mode"), [("new/run", "fresh"), ("", "resume"), ("", "overwrite")])
def test_a_location_that_cannot_be_written_is_refused_creating_nothing(read_only_dir, sub, mode):
    argv = [sys.executable, "-c", CLAIM, str(read_only_dir / sub), mode]
    result = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, check=True)
    assert result.stdout.strip().endswith("permission denied"), result
    assert len(result.stdout.splitlines()) == 1
    assert tree(read_only_dir) == ["checkpoint.pt"]


def test_an_unknown_mode_is_refused(tmp_path):
    refusal(tmp_path, "append", "unknown run directory mode 'append'")


# --- several directories at once -----------------------------------------------------------------


def test_claim_run_dirs_claims_all_or_none(tmp_path, hold):
    seeds = [tmp_path / "runs" / f"seed{i}" for i in range(3)]
    seeds[2].parent.mkdir()
    seeds[2].write_text("not a directory")
    with pytest.raises(RunDirError, match="seed2 is a file"):
        claim_run_dirs(seeds, "fresh")
    seeds[2].unlink()
    holder = hold(seeds[2])
    with pytest.raises(RunDirLocked, match=f"pid {holder.pid}"):
        claim_run_dirs(seeds, "fresh")
    assert tree(tmp_path) == ["runs", "runs/seed2", "runs/seed2/.saei.lock"]
    holder.kill()
    holder.wait()
    with claim_run_dirs(seeds, "fresh"):
        assert all(s.is_dir() for s in seeds)
    assert tree(tmp_path) == ["runs", "runs/seed2"]  # those the killed holder made


def test_claim_run_dirs_overwrites_nothing_unless_all_are_claimed(tmp_path, capsys):
    seeds = [tmp_path / f"seed{i}" for i in range(3)]
    for s in seeds[:2]:
        fill(s, ["metrics.csv", "checkpoint.pt", "notes.txt"])
    seeds[2].write_text("not a directory")
    before = tree(tmp_path)
    with pytest.raises(RunDirError, match="seed2 is a file"):
        claim_run_dirs(seeds, "overwrite", clear_now=True)
    assert tree(tmp_path) == before
    with claim_run_dirs(seeds[:2], "overwrite", clear_now=True):
        pass
    assert tree(tmp_path) == ["seed0", "seed0/notes.txt", "seed1", "seed1/notes.txt", "seed2"]
    assert capsys.readouterr().err.count("removing") == 2


# --- the reasons shared with saei-plot -----------------------------------------------------------


@pytest.mark.parametrize(
    ("err", "reason"),
    [
        (errno.EACCES, "permission denied"),
        (errno.ENAMETOOLONG, "file name too long"),
        (errno.ENOSPC, "no space left on device"),
        (errno.EROFS, "read-only file system"),
    ],
)
def test_os_error_reason_is_the_systems_words_in_lower_case(err, reason):
    assert os_error_reason(OSError(err, os.strerror(err), "/some/path")) == reason
    assert os_error_reason(OSError(err, "")) == reason


def test_unwritable_reason(tmp_path):
    assert unwritable_reason(tmp_path) is None
    assert unwritable_reason(tmp_path / "missing") == "no such file or directory"
