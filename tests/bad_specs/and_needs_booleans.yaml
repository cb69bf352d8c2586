# expect: tests/bad_specs/and_needs_booleans.yaml:5:11: low: 'and' needs booleans (a comparison), got a float scalar
extends: _base.yaml
terminations:
  low:
    expr: base_height and base_height < 0.1
