# expect: tests/bad_specs/max_two_args.yaml:5:11: peak: max() takes 1 argument, got 2; for the elementwise max of two values use maximum(a, b)
extends: _base.yaml
rewards:
  peak:
    expr: max(base_height, 0.3)
