"""Two-phase (supervised, then adversarial) trainer built on Lightning."""
