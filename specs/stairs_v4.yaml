# Rung 5 of the bipedal ladder (issue 16), third step: stairs_v3.yaml with falling made expensive.
# stairs_v3's teacher reaches level 9.7 of 10 but falls in ~10 % of 20 s episodes (MJX, 1024 robots): with
# gamma 0.97 (a 0.67 s horizon) a fall forfeits only ~22 of discounted return, about what one second of
# climbing at level 9 pays, and bipedal_fall_down at the report's scale -10 costs 0.2 (reward x dt) once.
# Change: bipedal_fall_down at -1000, so the step that ends an episode in a fall costs 20 on its own, as much
# again as the return it forfeits.  Nothing else changes (observation layout, the pit, the randomisation, the
# `fallen` termination), so a stairs_v3 checkpoint warm-starts it.
# Trainer settings used with it: --set ppo.gamma=0.97 --set ppo.learning_rate=3e-4 --set ppo.schedule=fixed.
name: stairs_v4
extends: stairs_v3.yaml

rewards:
  bipedal_fall_down: {scale: -1000.0}
