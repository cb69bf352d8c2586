# expect: tests/bad_specs/unknown_command.yaml:5:23: track: unknown command 'speed' (commands: vel)
extends: _base.yaml
rewards:
  track:
    expr: exp(-square(commands.speed - base_lin_vel.x))
