# expect: tests/bad_specs/unknown_param_name.yaml:5:47: gait: unknown name 'duty_factor'; declare it under params: (e.g. params: {duty_factor: 0.5}), or use a state field (rewardspec schema)
extends: _base.yaml
rewards:
  gait:
    expr: mean(mod(2.0 * episode_time, 1.0) < duty_factor)
