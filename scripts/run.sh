#!/usr/bin/env bash
# Install rewardspec and run the main job: check and compile the report's specs, train the bipedal
# plain teacher with RMA on MJX (the GPU if JAX sees one, else the CPU), evaluate it on MJX and on
# MuJoCo CPU (sim2sim), draw its learning curve and write its report page; ends with a summary.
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
CKPT="$RUN/checkpoints/latest.pt"

rewardspec check specs/*.yaml
rewardspec compile specs/stairs.yaml
if [ -d "$RUN" ]; then args=(--resume "$RUN"); else args=(--backend mjx --spec "$SPEC" --run-dir "$RUN"); fi
rma train "${args[@]}" --iterations 100000 --max-minutes "$MINUTES"
echo; echo "== eval on mjx (the training backend) =="
rma eval --checkpoint "$CKPT" --backend mjx --spec "$SPEC" \
  --num-envs "${EVAL_ENVS:-64}" --seconds "${EVAL_SECONDS:-10}" --json "$RUN/eval_mjx.json"
echo; echo "== eval on torch_mujoco (sim2sim: MuJoCo CPU) =="
rma eval --checkpoint "$CKPT" --backend torch_mujoco --spec "$SPEC" \
  --num-envs 16 --seconds 5 --json "$RUN/eval_torch_mujoco.json"
echo
rma curve --run-dir "$RUN" --out "$RUN/curve.png"
# The page's rollout runs on MuJoCo CPU (no second MJX compile); its eval table is the MJX eval above.
MUJOCO_GL="${MUJOCO_GL:-osmesa}" rma report "$RUN" --backend torch_mujoco --eval-json "$RUN/eval_mjx.json" \
  --out "$RUN/report.html"

python - "$RUN" "$SPEC" <<'EOF'
import json, os, sys
from rma.inspect.curve import load_curve
run, spec = sys.argv[1:]
c = load_curve(run)  # wall time summed over resumed segments
print(f"\n== summary ==\ntrained: teacher, {spec} on mjx: {len(c['steps'])} iterations, "
      f"{c['steps'][-1]:,.0f} env steps, {c['wall_s'][-1] / 60:.1f} min wall")
for backend in ("mjx", "torch_mujoco"):
    with open(os.path.join(run, f"eval_{backend}.json")) as fh:
        r = json.load(fh)
    print(f"eval {backend:<12}: fall_rate {r['fall_rate']:.3f} (falls {r['falls']}, time-outs {r['time_outs']}, "
          f"running {r.get('running', 0)}), survival {r.get('survival', float('nan')):.3f}, "
          f"forward_speed {r['forward_speed']:+.2f} m/s  ({r['num_envs']} envs, {r['seconds']:g} s)")
EOF
cat <<EOF
artefacts in $RUN/:
  checkpoints/latest.pt   the policy (rma eval / rma play --checkpoint $CKPT)
  metrics.csv, tb/        training metrics (tensorboard --logdir $RUN/tb)
  eval_mjx.json, eval_torch_mujoco.json   the two evals above
  curve.png               learning curves
  report.html             the run page (open it in a browser)
resume with: RUN=$RUN MINUTES=... bash scripts/run.sh
EOF
