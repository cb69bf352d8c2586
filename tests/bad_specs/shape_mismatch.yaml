# expect: tests/bad_specs/shape_mismatch.yaml:5:15: mix: '*': shapes (12,) and (4,) do not broadcast
extends: _base.yaml
rewards:
  mix:
    expr: sum(dof_vel * foot_contact)
