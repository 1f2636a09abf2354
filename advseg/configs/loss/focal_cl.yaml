defaults:
  - _base
  - _self_

terms:
  focal: {weight: 1.0}
  contextual: {weight: 0.001}
