supervised: null
generator: null
discriminator: null
