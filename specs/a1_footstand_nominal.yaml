# a1_footstand.yaml with every environment factor pinned at its nominal value: the first stage of
# the stand's randomisation curriculum (train here, then --init-from into a1_footstand.yaml), and
# the base of the pitch-term ablation (a1_footstand_ablate_*.yaml).
name: a1_footstand_nominal
extends: a1_footstand.yaml

randomization:
  friction: [1.0, 1.0]
  payload: [0.0, 0.0]
  com_offset: [0.0, 0.0]
  motor_strength: [1.0, 1.0]
  kp_factor: [1.0, 1.0]
  kd_factor: [1.0, 1.0]
