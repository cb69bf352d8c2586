# expect: tests/bad_specs/syntax_error.yaml:5:17: broken: syntax error: '(' was never closed
extends: _base.yaml
rewards:
  broken:
    expr: square(base_height
