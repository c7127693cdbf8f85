"""Training the BPNN: simulated training and verification data, and torch training.

- :mod:`stripescan.training.simdata`: frames rendered by the simulated rig (the
  material plates and scanned parts swept in exposure), synthetic and
  glow-pedestal profiles, and the held-out verification stripes (paper Fig. 9).
- :mod:`stripescan.training.train`: the 31-13-1 network in torch and its
  gradient-descent training (eq. 9-13).

The only package that imports torch; nothing on the measuring path imports it.
Neither module is imported here, so ``import stripescan.training.simdata`` does
not load torch.
"""
