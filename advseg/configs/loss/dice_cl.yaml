defaults:
  - _base
  - _self_

terms:
  dice: {weight: 1.0}
  contextual: {weight: 0.001}
