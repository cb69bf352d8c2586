# expect: tests/bad_specs/sum_of_scalar.yaml:5:11: height: sum() reduces over the last axis but its argument is a float scalar
extends: _base.yaml
rewards:
  height:
    expr: sum(base_height)
