# Table I at CPU size: the same rows and presets, shrunk by `common` (128 x 128 simulated frames,
# resnet18 encoders from random weights, random VGG19 features for CL, 4 + 2 epochs), 3 seeds,
# with the lambda_Adv = 0 control of each AdvSeg row.
# python scripts/ablate.py suite=table1_quick report_dir=experiments/table1_quick
name: table1_quick
seeds: [0, 1, 2]
baseline: U-Net w Dice+CL
plot_rows: [U-Net w CE, U-Net w Dice, U-Net w Dice+CL, UNet++, AdvSeg-Net(2), AdvSeg-Net(2) control]
test_data:
  root: sim-test-insertion-128x128-12x8-seed1000
  simulate: {n_sweeps: 12, frames_per_sweep: 8, image_size: [128, 128], seed: 1000, mode: insertion}
common:
  - data.image_size=[128,128]
  - data.num_workers=0
  - data.simulate.n_sweeps=16
  - data.simulate.frames_per_sweep=12
  - data.simulate.image_size=[128,128]
  - data.simulate.mode=insertion          # as committed at 893961e (the paper presets now train on both modes)
  - data.simulate.composite_fraction=0.0
  - generator.encoder=resnet18
  - generator.encoder_weights=null
  - loss.terms.contextual.vgg_weights=null
  - loss.terms.contextual.layers=[relu2_2]
  - phases.supervised_epochs=4
  - optim.supervised.lr=1e-3
  - optim.generator.lr=2e-4
  - optim.discriminator.lr=1e-4
  - scheduler.generator.step_size=2
  - scheduler.discriminator.step_size=2
  - trainer.enable_progress_bar=false
runs:
  - {name: U-Net w CE, experiment: unet_ce}
  - {name: U-Net w FL, experiment: unet_fl}
  - {name: U-Net w Dice, experiment: unet_dice}
  - {name: U-Net w FL+CL, experiment: unet_fl_cl}
  - {name: U-Net w Dice+CL, experiment: unet_dice_cl}
  - {name: Attention-UNet, experiment: attention_unet_dice_cl}
  - {name: UNet++, experiment: unetplusplus_dice_cl}
  - {name: DeepLabV3+, experiment: deeplabv3plus_dice_cl}
  - {name: AdvSeg-Net(1), experiment: advsegnet1, overrides: [phases.adversarial_epochs=2]}
  - {name: AdvSeg-Net(2), experiment: advsegnet2, overrides: [phases.adversarial_epochs=2]}
  - {name: AdvSeg-Net(1) control, experiment: advsegnet1, overrides: [phases.adversarial_epochs=2, loss.terms.adversarial.weight=0]}
  - {name: AdvSeg-Net(2) control, experiment: advsegnet2, overrides: [phases.adversarial_epochs=2, loss.terms.adversarial.weight=0]}
