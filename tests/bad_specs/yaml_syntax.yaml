# expect: tests/bad_specs/yaml_syntax.yaml:5:3: yaml: expected ',' or '}', but got '<scalar>'
extends: _base.yaml
rewards:
  alive: {expr: "1.0"
  other: 2
