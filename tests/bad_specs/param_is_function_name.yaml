# expect: tests/bad_specs/param_is_function_name.yaml:4:3: params: param 'exp' is a reserved name of the expression language
extends: _base.yaml
params:
  exp: 2.0
