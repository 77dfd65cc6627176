#!/usr/bin/env bash
# Creates .venv-rllib: RLlib's own virtual environment for the RLlib example
# and test. ray[rllib] pins gymnasium==1.2.2, while the main venv runs the
# newest Gymnasium, so the two cannot share one environment. The CPU build of
# torch is installed first so ray's torch requirement is met without a CUDA
# download. tests/test_rllib_surrogate.py skips when this venv is missing.
# The venv doubles as the oldest Gymnasium the library supports (1.2.2):
# tests/test_package.py runs saei's own test files in it.
#
#   bash scripts/rllib_venv.sh            # creates .venv-rllib (once)
#   bash scripts/rllib_venv.sh --force    # recreates it
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=.venv-rllib
if [[ "${1:-}" == "--force" ]]; then
    rm -rf "$VENV"
fi
if [[ -x "$VENV/bin/python" ]] && "$VENV/bin/python" -c "import ray.rllib, saei, pytest, scipy, stable_baselines3" 2>/dev/null; then
    echo "$VENV is ready"
    exit 0
fi
python3 -m venv "$VENV"
"$VENV/bin/pip" install --quiet torch==2.13.0
"$VENV/bin/pip" install --quiet "ray[rllib]==2.60.*" -e ".[testing,sb3]" pytest pytest-timeout scipy
"$VENV/bin/python" -c "import gymnasium, ray, saei; print('$VENV: ray', ray.__version__, 'gymnasium', gymnasium.__version__)"
