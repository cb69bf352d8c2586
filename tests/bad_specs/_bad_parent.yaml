# A parent with a bad term: children that extend it must get errors located here.
name: bad_parent
extends: _base.yaml
rewards:
  upright:
    expr: sum(square(projected_gravity.xw))
    scale: -1.0
