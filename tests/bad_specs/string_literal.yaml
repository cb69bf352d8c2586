# expect: tests/bad_specs/string_literal.yaml:5:18: evil: strings are not allowed
extends: _base.yaml
rewards:
  evil:
    expr: square('base_height')
