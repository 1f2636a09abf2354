defaults:
  - _base
  - _self_

# The paper's final loss: Dice + 0.001 CL, then + 0.1 Adv in phase 2.
terms:
  dice: {weight: 1.0}
  contextual: {weight: 0.001}
  adversarial: {weight: 0.1}
