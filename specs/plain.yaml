# The report's bipedal A1 on plain ground ("Quadruped robots walk bipedally using reward-based
# methods"): Table 1 (initial rotation), Table 2 (bipedal joint table), Table 3 plain column
# (reward scales) and Algorithms 1-4.  Where the report is vague the choice is commented here and
# listed in docs/specs.md.  Check it with:  rewardspec compile specs/plain.yaml
name: plain
robot: a1
episode_s: 20.0

# legged_gym's A1 PD control (policy step dt = sim_dt * decimation = 0.02 s).
control:
  sim_dt: 0.005
  decimation: 4
  kp: 20.0
  kd: 0.5
  action_scale: 0.25

init:
  # Table 1, written in legged_gym's x, y, z, w order: -90 deg about body y, nose up.
  # (0, -1, 0, 1) is not unit length; rewardspec normalises it and says so.
  base_quat: {xyzw: [0.0, -1.0, 0.0, 1.0]}
  base_pos: [0.0, 0.0, auto]   # z auto: the backend stands the lowest foot on the ground
  joints:                      # Table 2, bipedal column (rad)
    FL_hip: 0.2
    RL_hip: 0.7
    FR_hip: 0.2
    RR_hip: 0.7
    FL_thigh: -1.0
    RL_thigh: 1.5
    FR_thigh: -1.0
    RR_thigh: 1.5
    FL_calf: -2.2
    RL_calf: -0.8              # the report's value; just outside the URDF range (compile notes it)
    FR_calf: -2.2
    RR_calf: -0.8
  dof_pos_noise: 0.05          # rad, uniform +-, per joint
  base_pos_noise: 0.5          # m, uniform +- on x and y
  base_yaw_noise: 3.14159      # rad: any heading about world z
  base_vel_noise: 0.1          # m/s and rad/s: small, a standing biped is easy to topple

commands:
  # Forward speed along body z (the direction of travel when the nose points up), 0..3 m/s as in
  # the report's result.  The policy observes it; the report's rewards do not track it (it rewards
  # v_z^2 through lin_vel_z, Algorithm 1), so these specs keep it that way.  See handstand.yaml for
  # a spec that tracks its command.
  vel_z: {range: [0.0, 3.0], resample_s: 10.0}

# What rma eval reports (stairs.yaml and plain_tracking.yaml inherit it): the speed of travel is
# along body z in the nose-up stance, held against the vel_z command.
metrics:
  forward_speed: base_lin_vel.z
  tracking: commands.vel_z

params:
  min_base_height: 0.25        # m: trunk origin this low = down on the ground (bipedal stance ~0.5 m)
  min_uprightness: 0.5         # -projected_gravity.x = cos(tilt from upright); 0.5 = 60 deg

rewards:
  # Penalise high joint torques.
  torques:
    expr: sum(square(torques))
    scale: -0.0002
  # Penalise a high action rate.
  action_rate:
    expr: sum(square(actions - last_actions))
    scale: -0.05
  # Algorithm 1: reward speed along body z (forward), clipped so a fall cannot explode the gradient.
  lin_vel_z:
    expr: clip(square(base_lin_vel.z), 0.0, max_z_vel)
    scale: 1.0
    params: {max_z_vel: 9.0}
  # "Penalise x linear velocity" with a positive scale: body x is world-vertical in the stance, so
  # reward its absence with a positive kernel, maximal (1) at v_x = 0 (as ang_vel_z, Algorithm 2).
  lin_vel_x:
    expr: exp(-square(base_lin_vel.x) / sigma)
    scale: 0.5
    params: {sigma: 0.25}
  # "Penalise y linear velocity" (sideways), same positive kernel.
  lin_vel_y:
    expr: exp(-square(base_lin_vel.y) / sigma)
    scale: 1.0
    params: {sigma: 0.25}
  # "Penalise x angular velocity" (spinning about the vertical body x axis), same kernel.
  ang_vel_x:
    expr: exp(-square(base_ang_vel.x) / sigma)
    scale: 5.0
    params: {sigma: 0.25}
  # Algorithm 2, exactly: exp(-w_z^2 / 0.25), rotation about body z (the forward axis).
  ang_vel_z:
    expr: exp(-square(base_ang_vel.z) / 0.25)
    scale: 1.0
  # Algorithm 3: upright, gravity lies along body -x, so its y and z components are ~0; with the
  # negative scale of Table 3 this penalises leaning.
  bipedal_orientation:
    expr: sum(square(projected_gravity.yz))
    scale: -5.0
  # "Bipedal fall down": 1 when fallen (trunk tilted more than 60 deg from upright, or trunk on the
  # ground).  The same condition ends the episode (terminations.fallen), so it is paid once.
  bipedal_fall_down:
    expr: -projected_gravity.x < min_uprightness or base_height < min_base_height
    scale: -10.0
  # Algorithm 4 (Table 3: 0 on plain ground, so it is not computed here): legged_gym's torch.mean
  # over the env batch, hence env_mean.  MIN_H = -0.5 m.
  total_climb_height:
    expr: env_mean((base_height + terrain_level * height_interval - MIN_H) * terrain_level)
    scale: 0.0
    params: {MIN_H: -0.5}
  # Penalise thigh, calf and trunk contacts with the ground.
  collision:
    expr: undesired_contacts
    scale: -1.0

terminations:
  # Fallen: tilted more than 60 deg from the bipedal upright, or the trunk down on the ground.
  fallen:
    expr: -projected_gravity.x < min_uprightness or base_height < min_base_height

terrain:
  type: plane
  curriculum: false

# RMA environment factors, drawn per env at reset (the privileged e_t of the teacher).
randomization:
  friction: [0.5, 1.25]        # ground friction multiplier (legged_gym's range)
  payload: [0.0, 3.0]          # kg on the trunk
  com_offset: [-0.05, 0.05]    # m per axis, trunk centre of mass shift
  motor_strength: [0.9, 1.1]   # torque multiplier per joint (RMA)
  kp_factor: [0.9, 1.1]        # multiplier on kp
  kd_factor: [0.9, 1.1]        # multiplier on kd
  push_interval_s: 0.0         # no random pushes: the report mentions none
