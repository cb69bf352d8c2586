# expect: tests/bad_specs/division_by_zero.yaml:5:36: speed: division by zero
extends: _base.yaml
rewards:
  speed:
    expr: square(base_lin_vel.z) / 0
