# expect: tests/bad_specs/method_call.yaml:5:11: height: only the built-in functions can be called (e.g. square(x)); methods and computed callees are not allowed
extends: _base.yaml
rewards:
  height:
    expr: torques.sum()
