#!/usr/bin/env bash
# The test command of the README: set up .venv if needed, then run the whole test suite
# (unit tests and the smoke end-to-end run of reproduce_all.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_venv.sh
# OMP_WAIT_POLICY=PASSIVE: a stage that sets 2 torch threads beside the other worker would otherwise
# spin for its cores (no number changes: the policy decides how idle threads wait, not what they do).
export MUJOCO_GL=${MUJOCO_GL:-egl} PYTHONPATH=. OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
export OMP_WAIT_POLICY=${OMP_WAIT_POLICY:-PASSIVE}
# Two worker processes (pytest-xdist; TEST_WORKERS=0 runs in this one), each module on one worker
# so that its fixtures are built once; --durations lists the slowest tests at the end.
# --no-loadscope-reorder: hand the modules out in collection order, which tests/conftest.py starts
# with the smoke pipeline run (half the suite's work); xdist's default reorders them by their number
# of tests, which left that 2-test module near the end of the queue and the other worker idle beside it.
exec .venv/bin/python -m pytest -q -n "${TEST_WORKERS:-2}" --dist loadfile --no-loadscope-reorder \
    --durations=10 tests "$@"
