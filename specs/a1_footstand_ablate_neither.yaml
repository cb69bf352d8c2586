# Ablation of a1_footstand_nominal.yaml (issue 16, rung 1): both pitch-mode terms removed.
name: a1_footstand_ablate_neither
extends: a1_footstand_nominal.yaml

rewards:
  pitch_rate: null
  tilt_z: null
