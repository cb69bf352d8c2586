# expect: tests/bad_specs/unknown_field.yaml:5:18: speed: unknown name 'base_lin_vle' (did you mean 'base_lin_vel'?)
extends: _base.yaml
rewards:
  speed:
    expr: square(base_lin_vle.z)
