# expect: tests/bad_specs/leg_subset_twice.yaml:5:36: stance: [FL, RR, FL]: FL is selected twice; name each leg or joint once
extends: _base.yaml
rewards:
  stance:
    expr: sum(foot_contact[FL, RR, FL])
