#!/usr/bin/env bash
# The test command of the README: set up .venv if needed, then run the whole test suite
# (unit tests and the smoke end-to-end run of reproduce_all.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_venv.sh
export MUJOCO_GL=${MUJOCO_GL:-egl} PYTHONPATH=. OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
exec .venv/bin/python -m pytest -q tests "$@"
