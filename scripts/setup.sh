#!/usr/bin/env bash
# Create .venv (if missing) and install rewardspec into it.  `bash scripts/setup.sh test` adds the test tools.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x .venv/bin/python ] || python3 -m venv .venv
# torch==2.13.0 first: the CPU wheel on disk (a bare `torch` would pull a multi-GB CUDA build).
.venv/bin/python -m pip install -q torch==2.13.0 || .venv/bin/python -m pip install -q torch
if [ "${1:-}" = test ]; then extra="[test]"; else extra=""; fi
.venv/bin/python -m pip install -q -e ".${extra}"
# Headless rendering on the CPU (rma play and its tests) needs OSMesa.
if ! ldconfig -p 2>/dev/null | grep -q libOSMesa; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    apt-get install -y -q libosmesa6 >/dev/null || { apt-get update -q >/dev/null && apt-get install -y -q libosmesa6 >/dev/null; }
  else
    echo "warning: libOSMesa not found and cannot apt-get it; rendering will fail" >&2
  fi
fi
