# Particle-size convergence (seed §4.2, fig 20): mean radius from 100 µm to 1000 µm in the
# fixed 20 mm × 10 mm box, under both stiffness laws (SPEC erratum 10). The particle count
# follows from the 0.35 target porosity, so the small radii are the expensive cases
# (~4000 discs at 100 µm, ~40 at 1000 µm).
# Expected: with `deformability` (k_n = E_c·2·min(R_a,R_b)·t/(R_a+R_b), size-free in 2D)
# the modulus does not depend on the radius beyond packing scatter; with `seed` (eq 2.8,
# k_n = 2·E_c·(R_a+R_b)) it grows in proportion to R, and at Table 1's values some worlds
# cannot carry their own weight and fail with that reason (erratum 11).
# Read modulus_1pct_Pa (the seed's 1 % fit for this study) and modulus_Pa (0-10 %).
#   gelsweep submit examples/particle_size.yaml --wait
name: particle-size convergence
scenario: compression
base:
  cor: 0.1                 # [-]
  width: 0.02              # [m]
  height: 0.01             # [m]
  platen_speed: 1.0e-4     # [m/s]
sweep:
  radius: {start: 1.0e-4, stop: 1.0e-3, num: 10}   # [m]: 100, 200, ..., 1000 µm
  stiffness_law: [deformability, seed]
combine: grid
seeds: 3
tags: [seed, convergence]
