# expect: tests/bad_specs/unknown_robot.yaml:3:8: robot: unknown robot 'go1'; supported: a1
extends: _base.yaml
robot: go1
