# expect: tests/bad_specs/range_reversed.yaml:4:16: commands.vel.range: range is reversed: [3.0, 0.0] (lo must be <= hi)
extends: _base.yaml
commands:
  vel: {range: [3.0, 0.0]}
