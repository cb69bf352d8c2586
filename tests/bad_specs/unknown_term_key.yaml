# expect: tests/bad_specs/unknown_term_key.yaml:4:24: alive: unknown key 'scael' (did you mean 'scale'?)
extends: _base.yaml
rewards:
  alive: {expr: "1.0", scael: 2.0}
