signal:
  Diffusion: 200
