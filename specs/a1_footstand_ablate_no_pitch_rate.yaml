# Ablation of a1_footstand_nominal.yaml (issue 16, rung 1): the pitch_rate term removed.
name: a1_footstand_ablate_no_pitch_rate
extends: a1_footstand_nominal.yaml

rewards:
  pitch_rate: null
