# The paper's Table I: five U-Net loss rows, three architectures with Dice + CL, and AdvSeg-Net
# with DeepLabV3+ and UNet++ generators, plus a lambda_Adv = 0 control of each; at the paper's
# settings (experiment presets: ImageNet encoders, 512 x 512, 40 + 40 epochs), 3 seeds.
# python scripts/ablate.py suite=table1   (meant for a GPU)
name: table1
seeds: [0, 1, 2]
baseline: U-Net w Dice+CL
plot_rows: [U-Net w CE, U-Net w FL, U-Net w Dice, U-Net w FL+CL, U-Net w Dice+CL]
test_data:
  root: sim-test-insertion-657x671-seed1000
  simulate: {n_sweeps: 8, frames_per_sweep: 50, image_size: [657, 671], seed: 1000, mode: insertion}
common: []
runs:
  - {name: U-Net w CE, experiment: unet_ce}
  - {name: U-Net w FL, experiment: unet_fl}
  - {name: U-Net w Dice, experiment: unet_dice}
  - {name: U-Net w FL+CL, experiment: unet_fl_cl}
  - {name: U-Net w Dice+CL, experiment: unet_dice_cl}
  - {name: Attention-UNet, experiment: attention_unet_dice_cl}
  - {name: UNet++, experiment: unetplusplus_dice_cl}
  - {name: DeepLabV3+, experiment: deeplabv3plus_dice_cl}
  - {name: AdvSeg-Net(1), experiment: advsegnet1}
  - {name: AdvSeg-Net(2), experiment: advsegnet2}
  # Controls: the same phase 2 (epochs, learning rates, discriminator updates) with lambda_Adv = 0,
  # so that a difference to the AdvSeg rows is the adversarial term, not the extra epochs.
  - {name: AdvSeg-Net(1) control, experiment: advsegnet1, overrides: [loss.terms.adversarial.weight=0]}
  - {name: AdvSeg-Net(2) control, experiment: advsegnet2, overrides: [loss.terms.adversarial.weight=0]}
