# expect: tests/bad_specs/dunder_import.yaml:5:11: evil: dunder names like '__import__' are not allowed
extends: _base.yaml
rewards:
  evil:
    expr: __import__('os').system('true')
