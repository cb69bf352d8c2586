# expect: tests/bad_specs/extends_missing.yaml:3:10: extends: file not found: tests/bad_specs/no_such_parent.yaml
name: orphan
extends: no_such_parent.yaml
