#!/usr/bin/env bash
# The main job (README): installs what is missing, then runs the demo and writes pictures to outputs/.
# Extra arguments go to the demo CLI (see `--help`).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export PYOPENGL_PLATFORM=${PYOPENGL_PLATFORM:-egl}
.venv/bin/python -m gpocc_env.cli.demo "$@"
