# expect: tests/bad_specs/duplicate_key.yaml:5:3: yaml: duplicate key 'alive' (first at tests/bad_specs/duplicate_key.yaml:4:3)
extends: _base.yaml
rewards:
  alive: {expr: "1.0"}
  alive: {expr: "2.0"}
