#!/usr/bin/env bash
# Install rewardspec and run the main job: check and compile the report's specs, train the bipedal
# plain teacher with RMA on MJX (the GPU if JAX sees one, else the CPU), and evaluate it.
#   bash scripts/run.sh                       # CPU smoke scale: a few minutes of training
#   MINUTES=60 SPEC=specs/stairs.yaml bash scripts/run.sh   # on a GPU machine
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
export XLA_FLAGS="${XLA_FLAGS:-} --xla_cpu_enable_concurrency_optimized_scheduler=false"
SPEC="${SPEC:-specs/plain.yaml}"
MINUTES="${MINUTES:-3}"
RUN="${RUN:-runs/$(basename "$SPEC" .yaml)-teacher}"

rewardspec check specs/*.yaml
rewardspec compile specs/stairs.yaml
if [ -d "$RUN" ]; then args=(--resume "$RUN"); else args=(--backend mjx --spec "$SPEC" --run-dir "$RUN"); fi
rma train "${args[@]}" --iterations 100000 --max-minutes "$MINUTES"
rma eval --checkpoint "$RUN/checkpoints/latest.pt" --backend mjx --spec "$SPEC" \
  --num-envs "${EVAL_ENVS:-64}" --seconds "${EVAL_SECONDS:-10}" --json "$RUN/eval_mjx.json"
# sim2sim: the same checkpoint on MuJoCo CPU
rma eval --checkpoint "$RUN/checkpoints/latest.pt" --backend torch_mujoco --spec "$SPEC" \
  --num-envs 16 --seconds 5 --json "$RUN/eval_torch_mujoco.json"
echo "run directory: $RUN (resume with: RUN=$RUN MINUTES=... bash scripts/run.sh)"
