# expect: tests/bad_specs/where_condition_not_bool.yaml:5:17: gate: where() needs a boolean condition (a comparison), got a float scalar
extends: _base.yaml
rewards:
  gate:
    expr: where(base_height, 1.0, 0.0)
