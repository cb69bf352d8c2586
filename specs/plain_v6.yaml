# Rung 2 of the bipedal ladder (issue 16), fourth step: plain_v5.yaml with precise tracking paid twice as much.
# plain_v5's teacher walks at 2.79 m/s under a 3.0 m/s command (MJX, 1024 robots) and at 3.21 m/s under 3.5
# (MuJoCo CPU), so the speed is there and the 0.21 m/s shortfall is the reward's trade: near the command the
# narrow kernel's slope (2 e / sigma at e = 0.21 m/s) is worth ~2 per m/s at scale 1.5, apparently less than what
# the faster gait costs in the yaw-rate kernel (ang_vel_x, scale 5, the largest term) and the action rate.
# Change: track_vel_z at scale 3.0.  Nothing else changes (observation layout, randomisation, the `fallen`
# termination), so a plain_v5 checkpoint warm-starts it.
# Trainer settings used with it: --set ppo.gamma=0.97 --set ppo.learning_rate=1e-4 --set ppo.schedule=fixed.
# Measured (a 40-minute CPU finishing pass beside a plain_v5 control, docs/RESULTS.md): 2.82 against 2.78 m/s
# at a 3.0 command, for 7-12 against 2-5 falls of 128 on MuJoCo CPU (64 against 41 of 1024 on MJX).  Not the
# ladder's path; kept as the measured alternative.
name: plain_v6
extends: plain_v5.yaml

rewards:
  track_vel_z: {scale: 3.0}    # m/s-precise tracking: 1 on the command, 0.84 at 0.21 m/s off
