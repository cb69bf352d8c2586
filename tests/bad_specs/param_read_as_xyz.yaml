# expect: tests/bad_specs/param_read_as_xyz.yaml:7:17: gait: '==': shapes (4,) and (3,) do not broadcast: param 'phase_offset' ([0.5, 0, 0.5]) was read as x, y, z; a per-leg param is 4 numbers or {FR: .., FL: .., RR: .., RL: ..}
extends: _base.yaml
params:
  phase_offset: [0.5, 0.0, 0.5]
rewards:
  gait:
    expr: mean((foot_contact > 0.5) == (mod(2.0 * episode_time + phase_offset, 1.0) < 0.5))
