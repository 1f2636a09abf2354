# The paper's search space (Section II-C): six hyperparameters, random sampling, 200 trials.
name: paper
direction: maximize
monitor: val/iou
params:
  loss.terms.dice.weight: {type: float, low: 0.5, high: 1.0}
  loss.terms.contextual.weight: {type: float, low: 1.0e-4, high: 0.1, log: true}
  loss.terms.adversarial.weight: {type: float, low: 0.01, high: 0.5}
  # l_gen: the generator's learning rate, in both phases
  lr_gen: {type: float, low: 1.0e-5, high: 1.0e-2, log: true, targets: [optim.supervised.lr, optim.generator.lr]}
  # l_Adv: the discriminator's learning rate; the paper prints the upper bound as "3^-3", read as 3e-3
  lr_disc: {type: float, low: 1.0e-5, high: 3.0e-3, log: true, targets: [optim.discriminator.lr]}
  data.batch_size: {type: categorical, choices: [4, 8]}
