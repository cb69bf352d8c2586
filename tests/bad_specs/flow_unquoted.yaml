# expect: tests/bad_specs/flow_unquoted.yaml:4:36: height: unknown key '0.0' (inside {...} a comma or bracket ends the value: quote the expression, e.g. {expr: "clip(x, 0.0, 1.0)"})
extends: _base.yaml
rewards:
  height: {expr: clip(base_height, 0.0, lo), params: {lo: 1.0}}
