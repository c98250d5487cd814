#!/usr/bin/env bash
# Create (or reuse) .venv from requirements.txt. Re-installs only when requirements.txt changed.
# The live viewer of scripts/steer.py on a machine without a display (and its test in
# tests/test_steer.py, skipped without them) needs a virtual X display and two X tools:
#   apt-get install -y xvfb xdotool x11-apps     (Debian/Ubuntu; Mesa GL is libgl1-mesa-dri)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
stamp=.venv/.requirements.sha256
want=$(sha256sum requirements.txt | cut -d' ' -f1)
if [ -x .venv/bin/python ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
    exit 0
fi
echo "+ setting up .venv from requirements.txt (first run only)"
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
echo "$want" > "$stamp"
