# The stairs rung's first step (issue 16, rung 5): stairs_v2.yaml with 5 cm risers instead of 15 cm.
# A CPU probe of stairs_v2 (docs/RESULTS.md) showed the walking biped tripping at the first 15 cm step
# (22-25 % of envs fall per 0.5 s iteration, 1 M env steps did not improve it), so the step height is
# ramped across warm-started runs: 5 cm here, then stairs_v2's 15 cm (the eval's).  Only the riser
# height changes: stairs_v2's terms, the pit, the curriculum of spawn rings and the observation.
name: stairs_v2_low
extends: stairs_v2.yaml

terrain:
  step_height: 0.05      # m, = height_interval
