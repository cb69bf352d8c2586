# expect: tests/bad_specs/_cycle_b.yaml:2:10: extends: circular extends: cycle.yaml -> _cycle_b.yaml -> cycle.yaml
name: cycle
extends: _cycle_b.yaml
