# expect: tests/bad_specs/negative_noise.yaml:4:18: init.dof_pos_noise: must be >= 0, got -0.1
extends: _base.yaml
init:
  dof_pos_noise: -0.1
