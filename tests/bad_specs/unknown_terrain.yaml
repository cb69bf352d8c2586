# expect: tests/bad_specs/unknown_terrain.yaml:4:9: terrain.type: unknown terrain 'stairs' (did you mean 'pit_stairs'?) (choose plane, pit_stairs)
extends: _base.yaml
terrain:
  type: stairs
