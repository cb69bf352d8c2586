# The report's bipedal A1 climbing out of a square pit of 10 stair levels (0.15 m each):
# plain.yaml with Table 3's stairs column and the pit terrain.  Everything not written here
# (init, commands, control, the expressions, terminations) comes from plain.yaml.
name: stairs
extends: plain.yaml

rewards:
  lin_vel_z: {scale: 1.5}
  lin_vel_x: {scale: 2.0}
  total_climb_height: {scale: 10.0}   # Algorithm 4, on for the pit
  collision: {scale: 0.0}             # Table 3: 0 on stairs (the shins touch the steps)

terrain:
  type: pit_stairs
  num_levels: 10
  step_height: 0.15      # m, = height_interval
  step_width: 0.4        # m, tread depth of each level
  pit_size: 2.0          # m, flat pit floor
  curriculum: true       # legged_gym promotion/demotion of the spawn level
  max_init_level: 0      # everyone starts at the pit floor, as in the report's Figure 2
