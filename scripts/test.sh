#!/usr/bin/env bash
# Install rewardspec with its test tools and run the whole test suite (CPU only).
# Usage: bash scripts/test.sh [extra pytest args]
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "${VIRTUAL_ENV:-}" ]; then
  python3 -m venv .venv
  . .venv/bin/activate
fi
# torch==2.13.0 first: the CPU wheel (a bare `torch` would pull a multi-GB CUDA build).
python -m pip install -q torch==2.13.0
python -m pip install -q -e ".[test]"
export XLA_FLAGS="${XLA_FLAGS:-} --xla_cpu_enable_concurrency_optimized_scheduler=false"
# Headless rendering on the CPU (rma play, its tests) needs OSMesa.
if ! ldconfig -p 2>/dev/null | grep -q libOSMesa; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    apt-get install -y -q libosmesa6 >/dev/null || { apt-get update -q >/dev/null && apt-get install -y -q libosmesa6 >/dev/null; }
  else
    echo "warning: libOSMesa not found and cannot apt-get it; rendering tests will fail" >&2
  fi
fi
export MUJOCO_GL="${MUJOCO_GL:-osmesa}"
ruff check .
set +e
python -m pytest -q "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
  echo "error: pytest collected no tests" >&2
  exit 1
fi
exit "$rc"
