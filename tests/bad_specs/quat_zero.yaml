# expect: tests/bad_specs/quat_zero.yaml:4:21: init.base_quat.xyzw: quaternion has zero length
extends: _base.yaml
init:
  base_quat: {xyzw: [0.0, 0.0, 0.0, 0.0]}
