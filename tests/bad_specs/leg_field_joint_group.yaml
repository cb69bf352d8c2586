# expect: tests/bad_specs/leg_field_joint_group.yaml:5:28: feet: 'calves' selects joints; per-leg values take FR FL RR RL or front hind left right
extends: _base.yaml
rewards:
  feet:
    expr: sum(foot_contact[calves])
