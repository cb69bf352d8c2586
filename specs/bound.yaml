# A bound: the front pair strikes the ground together, then the hind pair, half a cycle later, at 2.5 Hz,
# while the A1 tracks a commanded forward speed.  The trunk pitches with every stride, so pitch and
# vertical speed are left free; roll is penalised.  A clock (sin/cos of the gait phase) is part of the
# observation.  Written from an empty file in docs/authoring.md, Part 2.  Standing pose, control and
# the other penalties as specs/trot.yaml.
name: bound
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
  joints: {FR_hip: -0.1, FR_thigh: 0.8, FR_calf: -1.5, FL_hip: 0.1, FL_thigh: 0.8, FL_calf: -1.5,
           RR_hip: -0.1, RR_thigh: 1.0, RR_calf: -1.5, RL_hip: 0.1, RL_thigh: 1.0, RL_calf: -1.5}
  base_yaw_noise: 3.14159
  base_vel_noise: 0.2

commands:
  vel_x: {range: [0.3, 1.2], resample_s: 10.0}   # m/s forward (body x)

params:
  gait_freq: 2.5                # Hz: one stride (front pair, then hind pair) per 0.4 s
  phase_offset: {FR: 0.0, FL: 0.0, RR: 0.5, RL: 0.5}   # cycles: the front pair together, the hind pair half a cycle later
  duty_factor: 0.4              # each pair is down 0.16 s of the 0.4 s stride: two short flights
  air_time_target: 0.2          # s: each foot swings 0.24 s
  tracking_sigma: 0.25
  min_command: 0.1              # m/s: below this no air time is paid
  min_base_height: 0.15         # m: trunk origin this low = trunk on the ground
  min_uprightness: 0.5          # -projected_gravity.z = cos(tilt); 0.5 = 60 deg

rewards:
  # Go at the commanded forward speed (body x).
  tracking_lin_vel:
    expr: exp(-square(commands.vel_x - base_lin_vel.x) / tracking_sigma)
    scale: 1.0
  # Go straight: no sideways drift, no turning.
  straight:
    expr: exp(-(square(base_lin_vel.y) + square(base_ang_vel.z)) / tracking_sigma)
    scale: 0.5
  # Each foot in contact exactly in the stance part of its pair's cycle (fraction of feet right).
  gait_contact:
    expr: mean((foot_contact > 0.5) == (mod(gait_freq * episode_time + phase_offset, 1.0) < duty_factor))
    scale: 1.0
  # The two feet of a pair together: left and right contact differ neither in front nor behind.
  pairs_together:
    expr: sum(square(foot_contact[FR, RR] - foot_contact[FL, RL]))
    scale: -0.5
  # Pay each touchdown for its flight beyond air_time_target, while moving is commanded.
  feet_air_time:
    expr: sum((foot_air_time - air_time_target) * foot_first_contact) * (commands.vel_x > min_command)
    scale: 1.0
  # Penalise feet sliding while in contact (planar foot speed squared).
  feet_slip:
    expr: sum(foot_contact * sum(square(foot_vel.xy)))
    scale: -0.04
  # Penalise roll, not pitch: a bound rocks nose up, nose down.
  roll:
    expr: square(projected_gravity.y) + 0.05 * square(base_ang_vel.x)
    scale: -1.0
  # Penalise joint torques.
  torques:
    expr: sum(square(torques))
    scale: -0.0002
  # Penalise joint accelerations (a bound needs some: half legged_gym's weight).
  dof_acc:
    expr: sum(square((last_dof_vel - dof_vel) / dt))
    scale: -1.25e-7
  # Penalise action changes.
  action_rate:
    expr: sum(square(actions - last_actions))
    scale: -0.01
  # Penalise thigh, calf and trunk contacts.
  collision:
    expr: undesired_contacts
    scale: -1.0

terminations:
  # Trunk on the ground or tilted past 60 degrees.
  fallen:
    expr: -projected_gravity.z < min_uprightness or base_height < min_base_height

observations:
  policy:                       # legged_gym's default layout with the stride clock after the command
    - {name: projected_gravity, expr: projected_gravity, noise: 0.05}
    - {name: base_ang_vel, expr: base_ang_vel, scale: 0.25, noise: 0.2}
    - {name: vel_x, expr: commands.vel_x}
    - {name: clock_sin, expr: "sin(2.0 * pi * gait_freq * episode_time)"}
    - {name: clock_cos, expr: "cos(2.0 * pi * gait_freq * episode_time)"}
    - {name: dof_pos, expr: dof_pos - default_dof_pos, noise: 0.01}
    - {name: dof_vel, expr: dof_vel, scale: 0.05, noise: 1.5}
    - {name: actions, expr: actions}

metrics:
  forward_speed: base_lin_vel.x     # what rma eval reports as the speed ...
  tracking: commands.vel_x          # ... and what it is held against

terrain:
  type: plane
  curriculum: false

randomization:                  # as specs/trot.yaml
  friction: [0.5, 1.25]
  motor_strength: [0.9, 1.1]
  kp_factor: [0.9, 1.1]
  kd_factor: [0.9, 1.1]
