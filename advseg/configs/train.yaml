# python scripts/train.py [experiment=quickstart] [generator=unet] [loss=dice_cl] key=value ...
defaults:
  - _self_
  - paths: default
  - sim: default
  - data: sim
  - augment: paper
  - generator: unetplusplus
  - discriminator: dcgan
  - loss: dice_cl_adv
  - trainer: default
  - scheduler: step        # step | cosine | onecycle | plateau | constant (per phase)
  - callbacks: default     # extra callbacks: callbacks=[early_stopping,lr_monitor,rich_progress_bar]
  - logger: tensorboard    # tensorboard | csv | mlflow | none
  - experiment: null
  - debug: null
  - override hydra/job_logging: stdout

task_name: train
run_name: ${generator.arch}
seed: 42
ckpt_path: null     # resume a killed run from its checkpoints/last.ckpt
trust_run_config: false  # on a resume, let the run folder's config.yaml instantiate targets outside torch.optim, Lightning, advseg
init_ckpt: null     # weights from another run (e.g. phase 2 from a phase-1 checkpoint)
channels_last: true # NHWC generator and loss networks: about 10-20 % faster training steps on CPU
monitor: val/iou
monitor_mode: max
checkpoint:
  select: last_phase       # best.ckpt links to: last_phase (phase 2 if it has epochs) | supervised | adversarial | overall
  best_weights_only: true  # best_<phase>.ckpt without optimizer state (last.ckpt keeps it, for resuming)

phases:
  supervised_epochs: 40    # phase 1: generator on L_Seg
  adversarial_epochs: 40   # phase 2: alternating G (L_Gen) and D (L_Adv) updates; 0 = baseline
  g_steps: 1               # generator updates per batch in phase 2
  d_steps: 1               # discriminator updates per batch in phase 2

optim:                     # any torch.optim class per phase: optim.supervised._target_=torch.optim.AdamW
  supervised: {_target_: torch.optim.Adam, lr: 1.0e-4, betas: [0.5, 0.999], weight_decay: 0.0}
  generator: {_target_: torch.optim.Adam, lr: 5.0e-5, betas: [0.5, 0.999], weight_decay: 0.0}
  discriminator: {_target_: torch.optim.Adam, lr: 1.0e-5, betas: [0.5, 0.999], weight_decay: 0.0}
  grad_clip: 0.0           # gradient-norm clipping inside the manual steps (0 = off)
  # Exponential moving average of the generator's weights after every generator step (0 = off): validation, best.ckpt
  # and every consumer of a checkpoint's generator.* weights use the average; the raw weights resume training.
  ema_decay: 0.0

val:
  threshold: 0.5
  # Validate phase 1 every k-th epoch (and at its last): best.ckpt is phase 2's best by default and phase 2 goes on from
  # phase 1's last weights, so a larger k only saves time (best_supervised.ckpt is then the best validated epoch)
  every_supervised: 1
  loss: null               # val/loss (every loss term again per validation batch): null = only when monitor=val/loss
  n_overlays: 4            # validation frames logged as image | truth | prediction

hydra:
  run:
    dir: ${paths.output_dir}
  output_subdir: null   # the run folder keeps its own config.yaml; nothing of Hydra's is written into it
  job:
    chdir: false
