defaults:
  - _base
  - _self_

terms:
  focal: {weight: 1.0}
