# expect: tests/bad_specs/param_shadows_field.yaml:4:3: params: param 'base_height' shadows the state field 'base_height'; rename it
extends: _base.yaml
params:
  base_height: 0.3
