# A gait of our own: the A1 balancing on its FRONT legs, nose down, hind legs in the air, and
# creeping along at a commanded speed.  Written without any Python: the same fields, functions and
# sections as plain.yaml (see docs/authoring.md for a walk-through of how it was made).
name: handstand
robot: a1
episode_s: 20.0

control:
  sim_dt: 0.005
  decimation: 4
  kp: 20.0
  kd: 0.5
  action_scale: 0.25

init:
  # +90 deg about body y (xyzw): nose down, body x points at the ground, body z (the back) points
  # forward in the world, which is where commands.vel goes.
  base_quat: {xyzw: [0.0, 1.0, 0.0, 1.0]}
  base_pos: [0.0, 0.0, auto]
  joints:
    # Front legs carry the robot: thigh -1.0 swings the thigh towards the nose (the ground), calf
    # -1.0 puts the foot almost straight under the hip (about 0.35 m from it).
    FR_hip: 0.0
    FR_thigh: -1.0
    FR_calf: -1.0
    FL_hip: 0.0
    FL_thigh: -1.0
    FL_calf: -1.0
    # Hind legs tucked up, out of the way.
    RR_hip: 0.0
    RR_thigh: 0.5
    RR_calf: -2.5
    RL_hip: 0.0
    RL_thigh: 0.5
    RL_calf: -2.5
  dof_pos_noise: 0.03
  base_pos_noise: 0.5
  base_yaw_noise: 3.14159
  base_vel_noise: 0.05

commands:
  vel: {range: [0.0, 0.5], resample_s: 10.0}   # m/s along body z (world-horizontal in this pose)

# What rma eval reports: travel is along body z (the back points forward), held against vel.
metrics:
  forward_speed: base_lin_vel.z
  tracking: commands.vel

params:
  min_base_height: 0.25     # m: the trunk this low = fallen (the stance is ~0.5 m)
  min_uprightness: 0.5      # projected_gravity.x = cos(tilt from nose-down); 0.5 = 60 deg

rewards:
  # Track the commanded speed along body z with a Gaussian kernel (1 when exact).
  track_vel:
    expr: exp(-square(commands.vel - base_lin_vel.z) / sigma)
    scale: 1.5
    params: {sigma: 0.25}
  # Nose down: gravity lies along body +x, so its y and z components should vanish.
  orientation:
    expr: sum(square(projected_gravity.yz))
    scale: -5.0
  # No bouncing along the (vertical) body x axis.
  lin_vel_x:
    expr: square(base_lin_vel.x)
    scale: -1.0
  # No tipping: angular velocity about body y and z tilts the trunk away from vertical.
  ang_vel_tilt:
    expr: sum(square(base_ang_vel.yz))
    scale: -0.05
  # Both front feet on the ground (a comparison promotes to 0/1).
  front_feet_down:
    expr: all(foot_contact[front] > 0.5)
    scale: 0.5
  # Hind feet up: each hind foot's height, saturating at max_height.
  hind_feet_up:
    expr: mean(minimum(foot_height[hind], max_height))
    scale: 2.0
    params: {max_height: 0.4}
  # Any hind foot touching the ground is a lost handstand step.
  hind_feet_contact:
    expr: sum(foot_contact[hind])
    scale: -1.0
  # Keep the tucked hind legs near their initial pose.
  hind_pose:
    expr: sum(square(dof_pos[hind] - default_dof_pos[hind]))
    scale: -0.5
  # A constant bonus for every step alive, so that balancing is worth more than falling early.
  alive:
    expr: "1.0"
    scale: 0.5
  # Paid once: the same condition ends the episode.
  fall_penalty:
    expr: projected_gravity.x < min_uprightness or base_height < min_base_height
    scale: -10.0
  # Torques and action rate as in the report's specs.
  torques:
    expr: sum(square(torques))
    scale: -0.0002
  action_rate:
    expr: sum(square(actions - last_actions))
    scale: -0.05
  # Thigh, calf or trunk on the ground.
  collision:
    expr: undesired_contacts
    scale: -1.0

terminations:
  fallen:
    expr: projected_gravity.x < min_uprightness or base_height < min_base_height

terrain:
  type: plane
  curriculum: false

# RMA environment factors, drawn per env at reset.
randomization:
  friction: [0.5, 1.25]        # ground friction multiplier
  payload: [0.0, 1.0]          # kg on the trunk: a handstand carries little
  com_offset: [-0.02, 0.02]    # m per axis: the balance point matters more than when walking
  motor_strength: [0.9, 1.1]   # torque multiplier per joint
  kp_factor: [0.9, 1.1]        # multiplier on kp
  kd_factor: [0.9, 1.1]        # multiplier on kd
