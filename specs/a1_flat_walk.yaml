# legged_gym's A1 flat-ground velocity tracking (legged_robot_config.py + a1_config.py defaults):
# the trainer's calibration task.  Four legs, standing pose, track (vel_x, vel_y, yaw_rate) commands
# with legged_gym's reward scales; only_positive_rewards = True (reward_clip_min: 0).
# Differences from legged_gym, each forced by what the canonical state offers:
#   - yaw rate is commanded directly (legged_gym's default derives it from a heading command);
#   - "base contact" termination is written geometrically: trunk origin below 0.15 m or tilted > 60 deg;
#   - dof_pos_limits (-10) needs the URDF soft limits, which are not a state field: left out.
# feet_air_time and dof_acc were added after policies/a1_flat_walk.pt was trained: that checkpoint was
# trained without them (they change the reward only, not the observation, so it still loads and plays).
name: a1_flat_walk
robot: a1
episode_s: 20.0
reward_clip_min: 0.0            # legged_gym only_positive_rewards

control:                        # legged_gym A1: P control, stiffness 20, damping 0.5, 4 x 5 ms
  sim_dt: 0.005
  decimation: 4
  kp: 20.0
  kd: 0.5
  action_scale: 0.25

init:
  base_quat: {wxyz: [1.0, 0.0, 0.0, 0.0]}
  base_pos: [0.0, 0.0, auto]
  joints:                       # legged_gym A1 default_joint_angles
    FL_hip: 0.1
    RL_hip: 0.1
    FR_hip: -0.1
    RR_hip: -0.1
    FL_thigh: 0.8
    RL_thigh: 1.0
    FR_thigh: 0.8
    RR_thigh: 1.0
    FL_calf: -1.5
    RL_calf: -1.5
    FR_calf: -1.5
    RR_calf: -1.5
  dof_pos_noise: 0.0            # legged_gym resets joints to 0.5..1.5 x default; a small absolute noise here
  base_pos_noise: 1.0
  base_yaw_noise: 3.14159
  base_vel_noise: 0.5           # legged_gym: root velocities U(-0.5, 0.5)

commands:                       # legged_gym command ranges, resampled every 10 s
  vel_x: {range: [-1.0, 1.0], resample_s: 10.0}
  vel_y: {range: [-1.0, 1.0], resample_s: 10.0}
  yaw_rate: {range: [-1.0, 1.0], resample_s: 10.0}

params:
  tracking_sigma: 0.25
  air_time_target: 0.5          # s: legged_gym pays flights longer than 0.5 s, penalises shorter ones
  min_command_norm: 0.1         # m/s: below this planar command legged_gym pays no air time
  min_base_height: 0.15         # m: trunk origin this low = trunk on the ground
  min_uprightness: 0.5          # -projected_gravity.z = cos(tilt); 0.5 = 60 deg

rewards:
  # Track the commanded planar velocity (body frame), exp kernel.
  tracking_lin_vel:
    expr: exp(-(square(commands.vel_x - base_lin_vel.x) + square(commands.vel_y - base_lin_vel.y)) / tracking_sigma)
    scale: 1.0
  # Track the commanded yaw rate.
  tracking_ang_vel:
    expr: exp(-square(commands.yaw_rate - base_ang_vel.z) / tracking_sigma)
    scale: 0.5
  # Penalise vertical velocity.
  lin_vel_z:
    expr: square(base_lin_vel.z)
    scale: -2.0
  # Penalise roll and pitch rates.
  ang_vel_xy:
    expr: sum(square(base_ang_vel.xy))
    scale: -0.05
  # Penalise joint torques.
  torques:
    expr: sum(square(torques))
    scale: -0.0002
  # Penalise action changes.
  action_rate:
    expr: sum(square(actions - last_actions))
    scale: -0.01
  # Penalise joint accelerations (finite difference of the joint velocities over one policy step).
  dof_acc:
    expr: sum(square((last_dof_vel - dof_vel) / dt))
    scale: -2.5e-7
  # Pay each touchdown for its flight time beyond 0.5 s, only while a planar velocity is commanded.
  feet_air_time:
    expr: >-
      sum((foot_air_time - air_time_target) * foot_first_contact)
      * (sqrt(square(commands.vel_x) + square(commands.vel_y)) > min_command_norm)
    scale: 1.0
  # Penalise thigh, calf and trunk contacts.
  collision:
    expr: undesired_contacts
    scale: -1.0
  # legged_gym's termination penalty (scale 0 there, kept at 0): checked, not computed.
  termination:
    expr: base_height < min_base_height
    scale: 0.0

terminations:
  fallen:
    expr: -projected_gravity.z < min_uprightness or base_height < min_base_height

terrain:
  type: plane
  curriculum: false

randomization:                  # legged_gym A1 flat: friction 0.5..1.25; RMA's motor/PD factors kept mild
  friction: [0.5, 1.25]
  payload: [0.0, 0.0]
  com_offset: [0.0, 0.0]
  motor_strength: [0.9, 1.1]
  kp_factor: [0.9, 1.1]
  kd_factor: [0.9, 1.1]
  push_interval_s: 0.0
