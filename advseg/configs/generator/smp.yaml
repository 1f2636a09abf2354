# Any segmentation-models-pytorch architecture by name: generator=smp generator.arch=fpn generator.encoder=efficientnet-b0
arch: fpn
encoder: resnet34
encoder_weights: null
init: null               # generator weights to start from: scripts/pretrain.py output or a run checkpoint
encoder_depth: 5
decoder_channels: null
