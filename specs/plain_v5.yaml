# Rung 2 of the bipedal ladder (issue 16), third step: plain_v4.yaml's walk with the command range
# widened to 0-3.5 m/s, so that 3 m/s (an eval command) lies inside the trained range instead of at
# its edge.  plain_v4's policy reached 2.75 m/s at a 3.0 command with 2.7 % falls (all tipping about
# body y): uniform commands on [0, 3] put only 7 % of training at 2.8-3.0, and the wide tracking kernel
# (sigma 2) pays 97 % of its maximum 0.25 m/s short.  Nothing else changes (observation layout,
# rewards, randomisation, the `fallen` termination), so a plain_v4 checkpoint warm-starts it.
# Trainer settings used with it: --set ppo.gamma=0.97 --set ppo.learning_rate=3e-4 --set ppo.schedule=fixed.
name: plain_v5
extends: plain_v4.yaml

commands:
  vel_z: {range: [0.0, 3.5], resample_s: 10.0}   # m/s along body z; the eval holds 0.5, 1.5 and 3.0
