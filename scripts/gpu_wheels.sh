#!/usr/bin/env bash
# Prepare what a GPU device call must carry (the card's image has torch and JAX but no MuJoCo/MJX):
#   .whl/      cp312 manylinux wheels of mujoco, mujoco-mjx and the pieces the image lacks
#   .whl_src/  pybullet_data/a1 (the A1 URDF + meshes): pybullet has no cp312 wheel, and only its data is needed
# Both folders are git-ignored; carry them: run(carry=[".whl", ".whl_src"], command="STEPS=... bash scripts/gpu_session.sh").
#   bash scripts/gpu_wheels.sh peer   -> .whl_peer/ only: brax 0.14.2 and the two of its imports the image lacks
#     (jaxopt, ml_collections; ~0.6 MB, pure Python) for bench/brax_peer.py; the image has flax, optax,
#     orbax-checkpoint, tensorstore, msgpack, rich, humanize, simplejson (KINDS.md's list).  Carry it beside the
#     others only for the peer step: carry=[".whl", ".whl_src", ".whl_peer"], STEPS="peer:..." (gpu_session.sh).
#     PEER_EXTRA="flax==0.12.8 optax==0.2.9" adds those (0.9 MB) should the image's versions not suit brax 0.14.2.
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-python3}"
plat=()
for p in manylinux_2_28_x86_64 manylinux_2_27_x86_64 manylinux_2_24_x86_64 manylinux_2_17_x86_64 manylinux2014_x86_64; do
  plat+=(--platform "$p")
done
if [ "${1:-}" = peer ]; then
  rm -rf .whl_peer && mkdir -p .whl_peer
  # shellcheck disable=SC2086  # $PEER_EXTRA: a list of pins
  for pkg in brax==0.14.2 jaxopt==0.8.5 ml_collections==1.1.0 ${PEER_EXTRA:-}; do
    "$PY" -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp "${plat[@]}" \
      -d .whl_peer "$pkg"
  done
  du -sh .whl_peer
  exit 0
fi
rm -rf .whl && mkdir -p .whl
# mujoco-studio (8.7 MB, the viewer; mujoco requires it but never imports it) stays behind: the call's carry is
# 64 MiB in all, the tracked tree included.
for pkg in mujoco==4.0.1 mujoco-core==4.0.1 mujoco-mjx==3.17.0 glfw pyopengl trimesh; do
  "$PY" -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp "${plat[@]}" -d .whl "$pkg"
done
data="$("$PY" -c 'import pybullet_data; print(pybullet_data.getDataPath())')"
rm -rf .whl_src && mkdir -p .whl_src/pybullet_data
cp -r "$data/a1" "$data/__init__.py" .whl_src/pybullet_data/
du -sh .whl .whl_src
