# expect: tests/bad_specs/decimation_not_whole.yaml:4:15: control.decimation: expected a whole number, got 2.5
extends: _base.yaml
control:
  decimation: 2.5
