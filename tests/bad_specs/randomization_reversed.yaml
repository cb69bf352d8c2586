# expect: tests/bad_specs/randomization_reversed.yaml:4:13: randomization.friction: range is reversed: [1.25, 0.5] (lo must be <= hi)
extends: _base.yaml
randomization:
  friction: [1.25, 0.5]
