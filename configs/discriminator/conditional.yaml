# The paper's DCGAN discriminator (published code: 16-32-64-128, dropout 0.25, mask only).
channels: [16, 32, 64, 128]
dropout: 0.25
negative_slope: 0.2
conditional: true    # scores (image, mask) pairs
head: global         # global (any input size) | flatten (the published linear head, sized from the input)
input_size: null
