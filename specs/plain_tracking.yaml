# An improved variant of the report's plain spec (not the report's own): the policy is paid for
# tracking its speed command instead of for going as fast as possible.  The report rewards
# v_z^2 (Algorithm 1, lin_vel_z), which grows with speed whatever vel_z asks for, so the command
# it observes carries no information about the reward; here lin_vel_z is switched off and a
# tracking kernel on the same body-z velocity takes its place.
name: plain_tracking
extends: plain.yaml

rewards:
  lin_vel_z: {scale: 0.0}     # the report's v_z^2 term, off (kept in the file for comparison)
  # legged_gym's tracking_lin_vel, along body z (forward when nose-up): 1 when on command.
  track_vel_z:
    expr: exp(-square(commands.vel_z - base_lin_vel.z) / sigma)
    scale: 1.5
    params: {sigma: 0.25}
