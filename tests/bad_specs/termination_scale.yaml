# expect: tests/bad_specs/termination_scale.yaml:4:34: low: terminations have no scale (they end the episode)
extends: _base.yaml
terminations:
  low: {expr: base_height < 0.2, scale: 2.0}
