# Rung 2 of the bipedal ladder (issue 16), second try: plain_v3.yaml's walk with a tracking reward the
# stand can climb.  plain_v3's only tracking term is a kernel of width sigma = 0.25 (m/s)^2: a robot
# standing still under a 1.5 m/s command earns exp(-9) of it, so the stand (which pays ~200 per
# episode through the stability kernels) was never left: 1.84 M CPU steps stood at 0.1-0.2 m/s.
# Change: a second, wide kernel (sigma 2.0) that still has a slope 3 m/s short of the command, while
# the narrow one keeps paying for precision near it.
# Trainer settings used with it: --set ppo.gamma=0.97 --set ppo.learning_rate=3e-4 --set ppo.schedule=fixed.
name: plain_v4
extends: plain_v3.yaml

rewards:
  # Coarse tracking: the gradient toward the commanded body-z speed from a standing start.
  track_vel_z_coarse:
    expr: exp(-square(commands.vel_z - base_lin_vel.z) / sigma)
    scale: 1.5
    params: {sigma: 2.0}
