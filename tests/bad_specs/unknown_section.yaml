# expect: tests/bad_specs/unknown_section.yaml:3:1: spec: unknown key 'rewrds' (did you mean 'rewards'?)
extends: _base.yaml
rewrds:
  alive: {expr: "1.0"}
