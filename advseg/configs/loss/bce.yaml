defaults:
  - _base
  - _self_

terms:
  bce: {weight: 1.0}
