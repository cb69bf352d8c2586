# expect: tests/bad_specs/scale_not_number.yaml:6:12: fast.scale: expected a number, got a string 'high'
extends: _base.yaml
rewards:
  fast:
    expr: square(base_lin_vel.z)
    scale: high
