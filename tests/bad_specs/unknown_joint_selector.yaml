# expect: tests/bad_specs/unknown_joint_selector.yaml:5:26: pose: unknown joint selector 'RL_thigth' (did you mean 'RL_thigh'?)
extends: _base.yaml
rewards:
  pose:
    expr: square(dof_pos[RL_thigth])
