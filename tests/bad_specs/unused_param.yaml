# expect: tests/bad_specs/unused_param.yaml:6:30: fast: param 'max_z_vle' is not used by the expression (did you mean 'max_z_vel'?)
extends: _base.yaml
rewards:
  fast:
    expr: clip(square(base_lin_vel.z), 0.0, max_z_vel)
    params: {max_z_vel: 9.0, max_z_vle: 9.0}
