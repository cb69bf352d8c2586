# A corner of a1_flat_walk.yaml's randomisation for the adaptation table (issue 18): the trunk's centre of mass shifted +5 cm on every axis (plain.yaml's bound: beyond this box, which has none).
# Factors not named keep the flat walk's ranges.  Eval: rma eval --allow-spec-change (same observation layout).
name: a1_flat_walk_corner_com_shift
extends: a1_flat_walk.yaml

randomization:
  com_offset: [0.05, 0.05]
