# expect: tests/bad_specs/vector_reward.yaml:5:11: speed: a reward must be one value per env, got a float (3,) xyz vector; reduce it with sum(), mean(), norm(), max() or min()
extends: _base.yaml
rewards:
  speed:
    expr: square(base_lin_vel)
