# Ablation of a1_footstand_nominal.yaml (issue 16, rung 1): the tilt_z term removed.
name: a1_footstand_ablate_no_tilt_z
extends: a1_footstand_nominal.yaml

rewards:
  tilt_z: null
