# expect: tests/bad_specs/kind_mismatch.yaml:5:15: mix: '*': cannot combine xyz values with joint values
extends: _base.yaml
rewards:
  mix:
    expr: sum(base_lin_vel * dof_pos[FR])
