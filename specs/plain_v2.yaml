# An improved variant of the report's bipedal plain spec (ours, not the report's; plain.yaml stays
# the report's reproduction).  What changed against plain.yaml, and why (measured on the CPU, see
# docs/RESULTS.md, "Bipedal plain at CPU scale (issue 10)"):
#
# 1. Stance: the hind feet under the centre of mass.  With Table 2's joints the whole-robot CoM
#    stands 0.07-0.18 m behind the hind feet (world x; the feet are on the belly side) and 0.1 m to
#    one side of them (both hind hips at +0.7 rad turn both legs the same way: RL's foot splays out
#    to y = +0.22 m, RR's folds in to y = 0.00 m), so the stance topples in 0.35 s with zero
#    actions.  Here the hips are mirrored (left +0.2, right -0.2, legged_gym's sign convention),
#    and the hind thigh 2.2 / calf -1.35 rad put the CoM within 5 mm of the mid-point of the hind
#    feet (feet at y = +-0.133 m, CoM 0.50 m above them); the calf is now inside its URDF range
#    [-2.697, -0.916] (the report's -0.8 pushes against the limit).  Zero-action survival:
#    0.35 s -> 0.94 s.
# 2. PD gains Kp 40 / Kd 1 (legged_gym's A1: 20 / 0.5).  Standing on two legs doubles each
#    leg's load: the hind knee carries ~8 Nm, which at Kp 20 sags the knee by ~0.4 rad before the
#    policy can push back (0.525 m -> 0.41 m trunk height in 0.2 s with zero actions).
# 3. Algorithm 1's v_z^2 is replaced by signed tracking of the speed command
#    (plain_tracking.yaml's term): v_z^2 pays for any speed, backwards included, and for
#    falling forward, and says nothing about the command the policy observes.
# 4. A base-height kernel (maximal at the stance's 0.5 m): pays for holding the posture
#    instead of sinking onto bent knees.
# Trainer setting used with it (not part of a spec): --set model.init_noise_std=0.5 (exploration
# noise of 0.125 rad instead of 0.25 rad of joint target at 50 Hz).
name: plain_v2
extends: plain.yaml

control:
  kp: 40.0                     # change 2
  kd: 1.0

init:
  joints:                      # change 1 (rad); front legs as in Table 2, front hips mirrored too
    FL_hip: 0.2
    RL_hip: 0.2
    FR_hip: -0.2
    RR_hip: -0.2
    FL_thigh: -1.0
    RL_thigh: 2.2
    FR_thigh: -1.0
    RR_thigh: 2.2
    FL_calf: -2.2
    RL_calf: -1.35
    FR_calf: -2.2
    RR_calf: -1.35

rewards:
  lin_vel_z: {scale: 0.0}      # change 3: the report's v_z^2, off (kept in the file for comparison)
  # Change 3: legged_gym's tracking_lin_vel along body z (forward when nose-up): 1 when on command.
  track_vel_z:
    expr: exp(-square(commands.vel_z - base_lin_vel.z) / sigma)
    scale: 1.5
    params: {sigma: 0.25}
  # Change 4: trunk height kept near the stance's (0.5 m); 1 on target, ~0.14 at 0.1 m off.
  base_height_kernel:
    expr: exp(-square(base_height - target_height) / sigma)
    scale: 1.0
    params: {target_height: 0.5, sigma: 0.005}
