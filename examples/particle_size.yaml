# Particle-size convergence (seed study): mean radius from 100 µm to 1000 µm in a fixed
# 20 mm × 10 mm box (the particle count follows from the 0.35 target porosity, so the
# small radii are the expensive cases: ~4000 particles at 100 µm, ~40 at 1000 µm).
# Expected: modulus and peak stress converge as the specimen holds more particles across;
# the largest radii show the scatter of too few particles (compare the seeds).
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
seeds: 3
tags: [seed, convergence]
