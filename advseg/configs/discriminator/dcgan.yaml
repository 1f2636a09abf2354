# The paper's DCGAN discriminator (Fig. 2b; published code: 16-32-64-128, dropout 0.25, mask only),
# with its linear head over the whole flattened feature map, sized from the training input.
channels: [16, 32, 64, 128]
dropout: 0.25
negative_slope: 0.2
conditional: false   # true: score (image, mask) pairs (discriminator=conditional)
head: flatten        # flatten (whole mask, the paper's) | patch (PatchGAN) | global (pooled patches)
input_size: null     # null: the letterboxed training input
# Soft predictions against hard {0,1} masks are told apart by their grey values alone. Remedies:
real_label: 1.0      # one-sided label smoothing: the target for real masks (e.g. 0.9)
real_noise: 0.0      # std of Gaussian noise added to real masks (clamped to [0, 1])
real_blur_px: 0.0    # Gaussian blur (sigma, pixels) of real masks, so their edges are soft like predictions
