# expect: tests/bad_specs/quat_without_convention.yaml:4:14: init.base_quat: expected a mapping of keys, got a list of 4
extends: _base.yaml
init:
  base_quat: [0.0, 0.0, 0.0, 1.0]
