# A corner of a1_flat_walk.yaml's randomisation for the adaptation table (issue 18): high friction (the box's 1.25), no payload.
# Factors not named keep the flat walk's ranges.  Eval: rma eval --allow-spec-change (same observation layout).
name: a1_flat_walk_corner_grippy
extends: a1_flat_walk.yaml

randomization:
  friction: [1.25, 1.25]
  payload: [0.0, 0.0]
