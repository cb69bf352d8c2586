# expect: tests/bad_specs/lambda.yaml:5:13: evil: lambdas are not allowed
extends: _base.yaml
rewards:
  evil:
    expr: "(lambda x: x)(base_height)"
