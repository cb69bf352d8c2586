# expect: tests/bad_specs/_bad_parent.yaml:6:40: upright: bad swizzle '.xw' on a float (3,) xyz vector with components 'xyz'
name: child
extends: _bad_parent.yaml
rewards:
  upright: {scale: -2.0}
