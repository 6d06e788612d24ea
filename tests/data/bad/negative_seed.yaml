seed: -3
