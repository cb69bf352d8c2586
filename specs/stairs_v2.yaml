# Rung 5 of the bipedal ladder (issue 16): the walking biped (plain_v4.yaml) climbs out of stairs.yaml's
# pit of 10 levels (0.15 m each), so a plain_v4 checkpoint warm-starts it (`rma train --init-from`: the
# observation layout is the same).
#
# What it changes against the report's stairs.yaml (Table 3's stairs column, Algorithm 4):
# - the walk underneath: plain_v4's stance, tracking and pitch-mode terms instead of plain.yaml's;
# - total_climb_height per env: the report's MEAN is legged_gym's torch.mean over the env batch, so
#   every env earns the batch's climb whatever it does itself; here each env earns its own climb
#   (base height above the pit floor times the level under its trunk), the credit PPO can assign;
# - collision 0 as in Table 3 (the shins touch the steps).
# The eval is stairs.yaml's: the same `fallen` termination, the randomisation at its full ranges, the pit
# with the curriculum of spawn levels; the metric is the highest level reached.
# Trainer settings used with it: --set ppo.gamma=0.97 --set ppo.learning_rate=3e-4 --set ppo.schedule=fixed.
name: stairs_v2
extends: plain_v4.yaml

rewards:
  # Algorithm 4 per env: height above the pit floor, weighted by the level under the trunk.
  total_climb_height:
    expr: (base_height + terrain_level * height_interval - MIN_H) * terrain_level
    scale: 10.0
    params: {MIN_H: -0.5}
  collision: {scale: 0.0}

terrain:
  type: pit_stairs
  num_levels: 10
  step_height: 0.15      # m, = height_interval
  step_width: 0.4        # m, tread depth of each level
  pit_size: 2.0          # m, flat pit floor
  curriculum: true       # legged_gym promotion/demotion of the spawn level
  max_init_level: 0      # everyone starts at the pit floor, as in the report's Figure 2
