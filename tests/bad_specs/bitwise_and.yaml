# expect: tests/bad_specs/bitwise_and.yaml:5:11: low: operator '&' is not supported (use 'and'/'or'/'not' for booleans)
extends: _base.yaml
terminations:
  low:
    expr: (base_height < 0.2) & (base_height > 0.0)
