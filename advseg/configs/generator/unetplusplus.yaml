arch: unetplusplus
encoder: resnet34
encoder_weights: null     # null | imagenet (from the local cache) | /path/to/encoder.pth
init: null               # generator weights to start from: scripts/pretrain.py output or a run checkpoint
encoder_depth: 5
decoder_channels: null    # null = the architecture's default
