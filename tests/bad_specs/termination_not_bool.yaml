# expect: tests/bad_specs/termination_not_bool.yaml:5:11: low: a termination must be one boolean per env (a comparison), got a float scalar
extends: _base.yaml
terminations:
  low:
    expr: base_height - 0.2
