# expect: tests/bad_specs/if_expression.yaml:5:11: gate: 'x if c else y' is not allowed; use where(c, x, y)
extends: _base.yaml
rewards:
  gate:
    expr: 1.0 if base_height > 0.3 else 0.0
