# A corner of a1_flat_walk.yaml's randomisation for the adaptation table (issue 18): weak motors: strength, Kp and Kd at the box's 0.9.
# Factors not named keep the flat walk's ranges.  Eval: rma eval --allow-spec-change (same observation layout).
name: a1_flat_walk_corner_weak_motors
extends: a1_flat_walk.yaml

randomization:
  motor_strength: [0.9, 0.9]
  kp_factor: [0.9, 0.9]
  kd_factor: [0.9, 0.9]
