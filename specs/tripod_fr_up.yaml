# A three-legged walk: the front right leg (FR) is held up, tucked under the trunk, and the other three
# step in turn (FL, then RR, then RL, a third of a cycle apart, at 1.5 Hz) while the A1 tracks a slow
# commanded forward speed.  The leg subset FL, RR, RL carries the gait terms; FR gets its own: off the
# ground, foot high, the leg held in its tucked starting pose.  A clock (sin/cos of the gait phase) is part of the
# observation.  Written from an empty file in docs/authoring.md, Part 2.  Control and penalties as
# specs/trot.yaml.
name: tripod_fr_up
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
  joints: {FR_hip: -0.1, FR_thigh: 0.8, FR_calf: -2.4, FL_hip: 0.1, FL_thigh: 0.8, FL_calf: -1.5,
           RR_hip: -0.1, RR_thigh: 1.0, RR_calf: -1.5, RL_hip: 0.1, RL_thigh: 1.0, RL_calf: -1.5}
  base_yaw_noise: 3.14159
  base_vel_noise: 0.1

commands:
  vel_x: {range: [0.1, 0.5], resample_s: 10.0}   # m/s forward (body x)

params:
  gait_freq: 1.5                # Hz: one cycle of the three stepping legs per 0.67 s
  phase_offset: {FR: 0.0, FL: 0.0, RR: 0.333, RL: 0.667}   # cycles; FR's 0 is never read (FR does not step)
  duty_factor: 0.667            # each stepping foot swings for a third of the cycle, one at a time
  fr_height: 0.12               # m: FR's foot this high above the ground is high enough
  tracking_sigma: 0.25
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
  # The stepping legs: each in contact exactly in the stance part of its cycle (fraction of the 3 right).
  gait_contact:
    expr: >-
      mean((foot_contact[FL, RR, RL] > 0.5)
           == (mod(gait_freq * episode_time + phase_offset[FL, RR, RL], 1.0) < duty_factor))
    scale: 1.0
  # FR held up: paid for its height, up to fr_height ...
  fr_up:
    expr: minimum(foot_height[FR], fr_height) / fr_height
    scale: 1.0
  # ... never touching the ground ...
  fr_contact:
    expr: foot_contact[FR]
    scale: -1.0
  # ... and kept in its tucked starting pose (init.joints: FR_calf -2.4), not waving about.
  fr_tucked:
    expr: sum(square(dof_pos[FR] - default_dof_pos[FR]))
    scale: -1.0
  # Penalise the stepping feet sliding while in contact (planar foot speed squared).
  feet_slip:
    expr: sum(foot_contact[FL, RR, RL] * sum(square(foot_vel[FL, RR, RL].xy)))
    scale: -0.04
  # Keep the trunk level (it leans away from the missing leg otherwise).
  orientation:
    expr: sum(square(projected_gravity.xy))
    scale: -1.0
  # Penalise vertical trunk velocity, roll and pitch rates.
  lin_vel_z:
    expr: square(base_lin_vel.z)
    scale: -2.0
  ang_vel_xy:
    expr: sum(square(base_ang_vel.xy))
    scale: -0.05
  # Penalise joint torques.
  torques:
    expr: sum(square(torques))
    scale: -0.0002
  # Penalise joint accelerations.
  dof_acc:
    expr: sum(square((last_dof_vel - dof_vel) / dt))
    scale: -2.5e-7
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
  policy:                       # legged_gym's default layout with the gait clock after the command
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
