# The first step of stairs_v3.yaml (issue 16, rung 5): the same spec with 5 cm risers instead of 15 cm,
# so the walk learns to climb before the risers reach the eval's height; a stairs_v3_low checkpoint
# warm-starts stairs_v3 (same observation layout).
name: stairs_v3_low
extends: stairs_v3.yaml

terrain:
  step_height: 0.05      # m, = height_interval
