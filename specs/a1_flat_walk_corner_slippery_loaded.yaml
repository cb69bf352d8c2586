# A corner of a1_flat_walk.yaml's randomisation for the adaptation table (issue 18): low friction (the box's 0.5) carrying 3 kg (plain.yaml's full payload: beyond this box, which has none).
# Factors not named keep the flat walk's ranges.  Eval: rma eval --allow-spec-change (same observation layout).
name: a1_flat_walk_corner_slippery_loaded
extends: a1_flat_walk.yaml

randomization:
  friction: [0.5, 0.5]
  payload: [3.0, 3.0]
