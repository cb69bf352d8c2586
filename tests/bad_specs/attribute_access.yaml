# expect: tests/bad_specs/attribute_access.yaml:5:23: evil: '.real': attribute access is not allowed (swizzles apply to xyz/wxyz vectors only)
extends: _base.yaml
rewards:
  evil:
    expr: sum(torques.real)
