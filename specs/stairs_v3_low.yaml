# Probe of the stairs rung (issue 16, rung 5): stairs_v2_low.yaml with the per-env climb term at scale 1
# instead of Table 3's 10.  At 10 the term pays (base height + level x riser + 0.5) x level x 10 per second,
# 112/s at level 8 of 5 cm risers against ~12/s for everything else the walk earns, so reaching a high
# level and falling there out-earns staying up: the CPU probe of stairs_v2_low climbed to a mean highest
# level of 8.1 and fell in 90 % of 20 s episodes.  At 1 a climb still pays as much as the walk itself.
name: stairs_v3_low
extends: stairs_v2_low.yaml

rewards:
  total_climb_height: {scale: 1.0}
