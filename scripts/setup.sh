#!/usr/bin/env bash
# Create .venv (if missing) and install rewardspec into it.  `bash scripts/setup.sh test` adds the test tools
# (pytest, ruff) and, as root, Chromium for the report page's rendering test.  One line per stage.
set -euo pipefail
cd "$(dirname "$0")/.."
stage() { echo "setup: $*"; }
apt_install() {  # apt_install PACKAGE: quiet apt-get install, refreshing the package lists once if needed
  apt-get install -y -q "$1" >/dev/null 2>&1 || { apt-get update -q >/dev/null && apt-get install -y -q "$1" >/dev/null; }
}
if [ ! -x .venv/bin/python ]; then stage "creating .venv"; python3 -m venv .venv; fi
# torch==2.13.0 first: the CPU wheel on disk (a bare `torch` would pull a multi-GB CUDA build).
stage "installing torch (CPU build)"
.venv/bin/python -m pip install -q torch==2.13.0 || .venv/bin/python -m pip install -q torch
if [ "${1:-}" = test ]; then extra="[test]"; else extra=""; fi
stage "installing rewardspec${extra} and its dependencies (jax, mujoco, mjx, pybullet, ...)"
.venv/bin/python -m pip install -q -e ".${extra}"
# Headless rendering on the CPU (rma play and its tests) needs OSMesa.
if ! ldconfig -p 2>/dev/null | grep -q libOSMesa; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    stage "installing libosmesa6 (headless rendering)"
    apt_install libosmesa6
  else
    echo "warning: libOSMesa not found and cannot apt-get it; rendering will fail" >&2
  fi
fi
# The rma report test renders the page in headless Chromium.
if [ "${1:-}" = test ] && ! command -v chromium >/dev/null; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    stage "installing chromium (report page test)"
    apt_install chromium
  else
    echo "warning: chromium not found and cannot apt-get it; the report rendering test will be skipped" >&2
  fi
fi
stage "done (activate with: source .venv/bin/activate)"
