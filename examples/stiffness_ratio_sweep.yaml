# Stiffness-ratio sweep (seed study): normal-to-shear contact stiffness k_n/k_s at fixed
# contact modulus. Expected: a larger k_n/k_s (softer shear springs) lowers the modulus.
# Size: 5 cases × 3 seeds × ~1000 particles (GPU recommended).
#   gelsweep submit examples/stiffness_ratio_sweep.yaml --wait
name: stiffness-ratio sweep
scenario: compression
base:
  cor: 0.1                 # [-]
  friction: 0.3            # [-]
  platen_speed: 1.0e-4     # [m/s]
sweep:
  stiffness_ratio: [0.5, 1.5, 2.5, 3.5, 4.5]   # k_n/k_s [-], > 0
seeds: 3
tags: [seed, stiffness-ratio]
