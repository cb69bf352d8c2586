# Rung 1 of the bipedal ladder (issue 16): the A1 stands on its hind legs, nose up, with a zero
# speed command, under plain.yaml's randomisation (friction, payload 0-3 kg, CoM +-5 cm, motor
# strength, kp and kd factors).  It starts from the report's nose-up initial state with
# plain_v2.yaml's stance (CoM over the hind feet, Kp 40 / Kd 1), not from four legs.
#
# What it adds to plain_v2.yaml, and why (CPU probes 1-2 of issue 16, torch_mujoco, 128 envs):
# - The hind feet stand side by side, so the support is a line along body y: tipping about body y
#   is an unsupported inverted pendulum (~0.5 m) that plain.yaml's terms never price.  Two terms
#   price it: a kernel on the body-y rate (pitch_rate) and a penalty on gravity's body-z component
#   (tilt_z, the tilt that rate integrates into).  Probe 2: episodes 1.7 s -> 19.85 s of 20 at 2 M
#   env steps with both (docs/RESULTS.md has the ablation: each alone, both, neither).
# - base_vel_noise 0.3 excites that mode from the first step, so it is met while exploring.
# - An alive term (uprightness, -projected_gravity.x) pays every step the trunk stays up.
# - The policy observes base_lin_vel and base_height (what a standing controller damps).
# The eval is unchanged: the same `fallen` termination, the randomisation at its full ranges.
# Trainer settings used with it (not part of a spec): --set ppo.gamma=0.97 --set model.init_noise_std=0.5.
name: a1_footstand
extends: plain_v2.yaml

init:
  base_vel_noise: 0.3          # m/s and rad/s, uniform +- per component (plain.yaml: 0.1)

commands:
  vel_z: {range: [0.0, 0.0], resample_s: 10.0}   # stand still; kept so the walk rung can warm-start

rewards:
  track_vel_z: {scale: 1.0}    # here: pays for standing still (command 0)
  # Alive: cos(tilt from the bipedal upright), ~1 per step while standing.
  alive:
    expr: -projected_gravity.x
    scale: 1.0
  # Pitch-mode damping: 1 at zero rate about body y (the axis the two-foot support cannot resist).
  pitch_rate:
    expr: exp(-square(base_ang_vel.y) / sigma)
    scale: 1.0
    params: {sigma: 0.25}
  # Tilt about body y moves gravity into body z: penalise that component on its own.
  tilt_z:
    expr: square(projected_gravity.z)
    scale: -5.0

observations:
  policy:
    - {name: projected_gravity, expr: projected_gravity, noise: 0.05}
    - {name: base_lin_vel, expr: base_lin_vel, scale: 2.0, noise: 0.1}
    - {name: base_ang_vel, expr: base_ang_vel, scale: 0.25, noise: 0.2}
    - {name: base_height, expr: base_height, noise: 0.01}
    - {name: vel_z, expr: commands.vel_z}
    - {name: dof_pos, expr: dof_pos - default_dof_pos, noise: 0.01}
    - {name: dof_vel, expr: dof_vel, scale: 0.05, noise: 1.5}
    - {name: actions, expr: actions}
