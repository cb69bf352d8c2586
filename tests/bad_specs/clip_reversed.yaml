# expect: tests/bad_specs/clip_reversed.yaml:5:11: fast: clip() bounds are reversed: lo 9.0 > hi 0.0
extends: _base.yaml
rewards:
  fast:
    expr: clip(square(base_lin_vel.z), 9.0, 0.0)
