# expect: tests/bad_specs/numeric_index.yaml:5:26: pose: index by name, not by number (e.g. dof_pos[RL_thigh]), got [3]
extends: _base.yaml
rewards:
  pose:
    expr: square(dof_pos[3])
