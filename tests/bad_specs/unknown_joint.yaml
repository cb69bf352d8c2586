# expect: tests/bad_specs/unknown_joint.yaml:5:5: init.joints: unknown joint 'FR_thight' (did you mean 'FR_thigh'?)
extends: _base.yaml
init:
  joints:
    FR_thight: 0.8
