# expect: tests/bad_specs/bad_swizzle.yaml:5:31: speed: bad swizzle '.w' on a float (3,) xyz vector with components 'xyz'
extends: _base.yaml
rewards:
  speed:
    expr: square(base_lin_vel.w)
