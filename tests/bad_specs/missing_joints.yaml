# expect: tests/bad_specs/missing_joints.yaml:4:11: init.joints: missing joints: RR_hip, RR_thigh, RR_calf, RL_hip, RL_thigh, RL_calf
name: missing_joints
init:
  joints: {FR_hip: 0.0, FR_thigh: 0.8, FR_calf: -1.5, FL_hip: 0.0, FL_thigh: 0.8, FL_calf: -1.5}
rewards:
  alive: {expr: "1.0"}
