#!/usr/bin/env bash
# Installs everything gpocc-env needs into .venv in the repository (idempotent, quick when done).
#  - system libraries for headless EGL rendering (Mesa), through apt-get when root;
#  - the pinned CPU build of PyTorch when the venv has no torch (a bare `torch` requirement would
#    pull a multi-GB CUDA build);
#  - the package itself, editable, with the extras named in $GPOCC_EXTRAS (default: dev).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
PY=${PYTHON:-python3}
EXTRAS=${GPOCC_EXTRAS:-dev}
TORCH_PIN=${GPOCC_TORCH:-torch==2.13.0}

log() { echo "[setup] $*" >&2; }

# 1. System libraries for EGL (libEGL + Mesa's EGL driver, llvmpipe through libgl1-mesa-dri).
need_pkgs=()
ldconfig -p 2>/dev/null | grep -q 'libEGL.so.1 ' || need_pkgs+=(libegl1)
ldconfig -p 2>/dev/null | grep -q 'libEGL_mesa.so.0' || need_pkgs+=(libegl-mesa0)
ldconfig -p 2>/dev/null | grep -q 'libGL.so.1 ' || need_pkgs+=(libgl1)
ldconfig -p 2>/dev/null | grep -q 'libgbm.so.1' || need_pkgs+=(libgbm1)
compgen -G '/usr/lib/*/dri/swrast_dri.so' >/dev/null || compgen -G '/usr/lib/*/dri/libdril_dri.so' >/dev/null \
  || need_pkgs+=(libgl1-mesa-dri)
if [ ${#need_pkgs[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    log "installing system packages for EGL: ${need_pkgs[*]}"
    DEBIAN_FRONTEND=noninteractive apt-get update -qq >/dev/null
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need_pkgs[@]}" >/dev/null
  else
    log "missing system libraries for headless rendering; install them with:"
    log "  sudo apt-get install -y ${need_pkgs[*]}"
    exit 1
  fi
fi

# 2. The virtual environment.
if [ ! -x .venv/bin/python ]; then
  log "creating .venv with $($PY --version 2>&1)"
  "$PY" -m venv .venv
  .venv/bin/python -m pip install -q --upgrade pip >/dev/null
fi
VPY="$ROOT/.venv/bin/python"

# 3. Pinned CPU torch first, when none is present.
# (find_spec looks the package up without importing it: importing torch costs seconds)
if ! "$VPY" -c "import importlib.util, sys; sys.exit(importlib.util.find_spec('torch') is None)" >/dev/null 2>&1; then
  log "installing $TORCH_PIN (CPU build)"
  "$VPY" -m pip install -q "$TORCH_PIN"
fi

# 4. The package and its extras; skipped when pyproject.toml has not changed since the last install.
stamp=".venv/.gpocc-installed-$EXTRAS"
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  log "installing gpocc-env[$EXTRAS] (editable)"
  "$VPY" -m pip install -q -e ".[$EXTRAS]"
  touch "$stamp"
fi
log "ready: $("$VPY" -c 'from importlib.metadata import version as v; print("torch " + v("torch") + ", gymnasium " + v("gymnasium"))')"
