# expect: tests/bad_specs/empty_expression.yaml:4:20: nothing: empty expression
extends: _base.yaml
rewards:
  nothing: {expr: "  "}
