# Rung 2 of the bipedal ladder (issue 16): the A1 walks on its hind legs, nose up, tracking a body-z
# speed command of 0-3 m/s, under plain.yaml's randomisation.  plain_v2.yaml's successor: it extends
# the stand (a1_footstand.yaml) so a stand checkpoint warm-starts it (`rma train --init-from`: the
# observation layout is the same).
#
# What it adds to the report's plain.yaml (Table 3), all measured on the CPU first (docs/RESULTS.md):
# - plain_v2.yaml: the stance with the CoM over the hind feet, Kp 40 / Kd 1, signed tracking of the
#   command (track_vel_z) instead of Algorithm 1's v_z^2 (lin_vel_z, scale 0), a base-height kernel;
# - a1_footstand.yaml: the pitch-mode terms (pitch_rate: a kernel on the body-y rate; tilt_z: a
#   penalty on gravity's body-z component), an alive term, base velocity noise 0.3 at reset, and
#   base_lin_vel / base_height in the observation.
# Its eval is the report's: the same `fallen` termination, randomisation at the full ranges.
# Trainer settings used with it: --set ppo.gamma=0.97 --set model.init_noise_std=0.5.
name: plain_v3
extends: a1_footstand.yaml

commands:
  vel_z: {range: [0.0, 3.0], resample_s: 10.0}   # m/s along body z (forward when nose-up)

rewards:
  track_vel_z: {scale: 1.5}    # plain_v2's weight: walking at the command is the task again
