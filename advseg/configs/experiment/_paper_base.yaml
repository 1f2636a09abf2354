# @package _global_
# The paper's training set-up (Section II-C): 512 x 512 input, batch 8, 40 + 40 epochs, Adam,
# ImageNet encoder weights, phase 1 lr 1e-4, phase 2 G 5e-5 / D 1e-5 halved every 8 epochs (train.yaml's optim defaults).
data:
  image_size: [512, 512]
  batch_size: 8
  num_workers: 4
  simulate:
    n_sweeps: 64
    frames_per_sweep: 40
    image_size: [657, 671]
    seed: 0
    mode: both              # insertion and transverse sweeps: the model serves the robot loop too
    composite_fraction: 0.5 # half the sweeps on real needle-free tissue (the vendored background library)
generator:
  encoder: resnet34
  encoder_weights: imagenet   # the paper's ImageNet start (smp's Hugging Face weights; offline: fill the cache it names)
phases:
  supervised_epochs: 40
  adversarial_epochs: 40
