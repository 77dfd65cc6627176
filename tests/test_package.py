"""House rules checked on the tree: light imports, lint, format, types."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_import_saei_loads_gymnasium_and_numpy_only():
    heavy = (
        "torch",
        "agents",
        "stable_baselines3",
        "matplotlib",
        "ray",
        "ale_py",
        "hypothesis",
        "scipy",
    )
    code = f"import sys, saei; print([m for m in {heavy!r} if m in sys.modules])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.slow
@pytest.mark.parametrize(
    "command",
    [
        ["ruff", "check", "."],
        ["ruff", "format", "--check", "."],
        ["mypy"],  # the files pyproject.toml names: saei, agents, benchmarks, examples
    ],
    ids=["ruff-check", "ruff-format", "mypy"],
)
def test_static_checks_are_clean(command):
    result = subprocess.run(
        [sys.executable, "-m", *command], cwd=ROOT, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stdout + result.stderr


def test_ci_runs_exactly_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    blocks = [b.split("```", 1)[0].strip() for b in readme.split("```bash\n")[1:3]]
    assert blocks[1].endswith("python -m pytest")
    assert blocks[1] in (ROOT / ".ci" / "run").read_text().splitlines()


OLDEST_GYMNASIUM_VENV = ROOT / ".venv-rllib" / "bin" / "python"
CORE_TESTS = [
    "tests/test_simplex.py",
    "tests/test_sampling.py",
    "tests/test_wrappers.py",
    "tests/test_vector.py",
    "tests/test_policy.py",
    "tests/test_registration.py",
    "tests/test_mdp.py",
    "tests/test_tabular_env.py",
    "tests/test_short_corridor.py",
    "tests/test_theorem.py",
    "tests/test_testing.py",
    "saei",
]


@pytest.mark.slow
@pytest.mark.skipif(
    not OLDEST_GYMNASIUM_VENV.exists(),
    reason="no .venv-rllib (Gymnasium 1.2.2): create it with `bash scripts/rllib_venv.sh`",
)
def test_saei_passes_its_tests_on_gymnasium_1_2_2():
    version = subprocess.run(
        [str(OLDEST_GYMNASIUM_VENV), "-c", "import gymnasium; print(gymnasium.__version__)"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    assert version == "1.2.2"
    result = subprocess.run(
        [str(OLDEST_GYMNASIUM_VENV), "-m", "pytest", "-q", "-p", "no:cacheprovider", *CORE_TESTS],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert result.returncode == 0, result.stdout[-5000:] + result.stderr[-2000:]


def test_the_version_has_one_source_read_by_pyproject():
    import tomllib

    import saei

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in project["project"]
    assert "version" in project["project"]["dynamic"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "saei.__version__"}
    assert isinstance(saei.__version__, str) and saei.__version__.count(".") >= 2


def test_every_public_name_is_exported_and_exists():
    import saei

    assert "register_envs" in saei.__all__
    assert sorted(saei.__all__) == saei.__all__
    for name in saei.__all__:
        assert hasattr(saei, name), name


def test_the_sb3_presets_import_without_sb3():
    code = "import sys, saei.integrations.sb3_presets; print('stable_baselines3' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
