# expect: tests/bad_specs/swizzle_on_joints.yaml:5:26: pose: joints and legs are selected with brackets: [RL_thigh], not .RL_thigh
extends: _base.yaml
rewards:
  pose:
    expr: square(dof_pos.RL_thigh)
