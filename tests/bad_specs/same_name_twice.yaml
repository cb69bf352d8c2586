# expect: tests/bad_specs/same_name_twice.yaml:4:3: low: 'low' names both a reward and a termination; give them different names
extends: _base.yaml
rewards:
  low: {expr: base_height < 0.2, scale: -1.0}
