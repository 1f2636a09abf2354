# @package _global_
# CPU-sized AdvSeg-Net: 128 x 128 frames, U-Net on resnet18's first four stages, Dice + BCE + CL, then + Adv. Half the sweeps
# are composites (simulated needles on real needle-free tissue from the vendored background
# library; 30 % of their needle frames seen across the needle), the simulated half alternates
# insertion and transverse sweeps (mode=both: the model also finds the short line the robot's
# transverse search needs). The paper's augmentation: the best of the recipes in
# benchmarks/domain.md at this budget (augment=domain underfits in 8 epochs). Random VGG19
# features (no weights are downloaded; recorded in meta.json).
defaults:
  - override /generator: unet
  - override /loss: dice_cl_adv

run_name: quickstart
data:
  image_size: [128, 128]
  batch_size: 8
  simulate:
    n_sweeps: 40
    frames_per_sweep: 12   # 480 frames: 48 steps an epoch (benchmarks/demo.md)
    image_size: [128, 128]
    seed: 0
    mode: both
    composite_fraction: 0.5
sim:
  background:
    transverse_fraction: 0.3   # composites seen across the needle too: its short line on real tissue
generator:
  encoder: resnet18
  # The encoder's first four stages (stride 16, no 512-channel stage) and a quarter-width decoder: on a 2-core
  # AVX2-only EPYC whose matrix multiply runs at 48 GFLOP/s (the previous make demo 2.8x as long as on the host of 1eb4bba's numbers) a
  # generator + Dice + BCE step of batch 8 takes 0.73 s instead of 1.37 (the half-width, five-stage network of 1fe5d87-5065793,
  # decoder [128,64,32,16,8]). Held-out IoU over training seeds 42, 1, 2: 0.368, 0.343, 0.414 (mean 0.375) against
  # 0.359, 0.370, 0.371 (0.367); make demo there 681 s against 1138 s side by side (benchmarks/demo.md)
  encoder_depth: 4
  decoder_channels: [32, 16, 8, 8]
loss:
  terms:
    # Dice + BCE (+ the paper's CL and Adv): BCE's per-pixel gradient on the thin needle. Held-out IoU over training
    # seeds 42, 1, 2 on one 2-core AVX2 EPYC: 0.359, 0.370, 0.371 against 0.344, 0.333, 0.329 without it, at the
    # same cost (benchmarks/demo.md)
    bce: {weight: 1.0}
    contextual:
      vgg_weights: null
      layers: [relu2_2]
      # VGG19 on 32 x 32 pooled masks (the same Eq. 2, weight 0.001): on the slow EPYC above 0.13 s a step instead
      # of 0.48 at 64 x 64 (2x pooling, 1fe5d87-5065793)
      downsample: 4
phases:
  supervised_epochs: 12
  adversarial_epochs: 3
val:
  # Phase 1 validated at epochs 4, 8 and 12 only: best.ckpt is phase 2's best, so the model is the same (tested) and
  # 9 validation passes fewer (benchmarks/demo.md)
  every_supervised: 4
optim:
  supervised: {lr: 1.0e-3}
  generator: {lr: 2.0e-4}
  discriminator: {lr: 1.0e-4}
scheduler:
  # Phase 1 decays to 1e-5 (cosine): at a constant 1e-3 the validation IoU swung 0.33-0.50 from one
  # epoch to the next, so the "best" checkpoint was a matter of luck (37/45 robot trials against 41/45).
  supervised: {_target_: torch.optim.lr_scheduler.CosineAnnealingLR, eta_min: 1.0e-5}
  generator: {step_size: 2}
  discriminator: {step_size: 2}
