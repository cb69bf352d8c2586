# expect: tests/bad_specs/comprehension.yaml:5:16: evil: comprehensions are not allowed
extends: _base.yaml
rewards:
  evil:
    expr: "sum([x for x in torques])"
