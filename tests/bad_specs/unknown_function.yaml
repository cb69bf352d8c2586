# expect: tests/bad_specs/unknown_function.yaml:5:11: lin_vel_z: unknown function 'sqaure' (did you mean 'square'?)
extends: _base.yaml
rewards:
  lin_vel_z:
    expr: sqaure(base_lin_vel.z)
