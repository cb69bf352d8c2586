# A small valid spec the bad specs extend (files starting with _ are not bad specs themselves).
name: base
init:
  base_quat: {wxyz: [1.0, 0.0, 0.0, 0.0]}
  joints: {FR_hip: 0.0, FR_thigh: 0.8, FR_calf: -1.5, FL_hip: 0.0, FL_thigh: 0.8, FL_calf: -1.5,
           RR_hip: 0.0, RR_thigh: 0.8, RR_calf: -1.5, RL_hip: 0.0, RL_thigh: 0.8, RL_calf: -1.5}
commands:
  vel: {range: [0.0, 1.0]}
rewards:
  alive: {expr: "1.0", scale: 1.0}
terminations:
  low: {expr: base_height < 0.2}
