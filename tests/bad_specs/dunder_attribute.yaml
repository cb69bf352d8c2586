# expect: tests/bad_specs/dunder_attribute.yaml:5:23: evil: dunder names like '__class__' are not allowed
extends: _base.yaml
rewards:
  evil:
    expr: base_height.__class__
