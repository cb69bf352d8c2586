# Rung 5 of the bipedal ladder (issue 16), second try: stairs_v2.yaml with the per-env climb term at
# scale 1 instead of Table 3's 10.  At 10 the term pays (base height + level x riser + 0.5) x level x 10
# per second, 112/s at level 8 of 5 cm risers against ~12/s for everything else the walk earns, so
# reaching a high level and falling there out-earns staying up: the CPU probes of stairs_v2 and
# stairs_v2_low fell in ~90 % of 20 s episodes (docs/RESULTS.md).  At 1 a climb pays about what the walk
# itself does.  The eval is stairs.yaml's pit at 15 cm; stairs_v3_low.yaml is the 5 cm step before it.
name: stairs_v3
extends: stairs_v2.yaml

rewards:
  total_climb_height: {scale: 1.0}
