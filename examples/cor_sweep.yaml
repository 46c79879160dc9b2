# COR sweep (seed study, §3.6): how the normal coefficient of restitution e changes the
# compressive response of a 2D hydrogel specimen (uniaxial, confined; Table 1 material).
# Expected: modulus and peak stress depend only weakly on e at quasi-static loading; a
# strong trend means the loading is too fast (check the metric inertial_number_max).
# Size: 5 cases × ~1000 particles; a GPU minute-scale run, tens of minutes on a CPU.
#   gelsweep submit examples/cor_sweep.yaml --wait
# The front page's button runs a CPU-sized version (150 particles, faster platen).
name: COR sweep
scenario: compression
base:
  mode: confined
  max_strain: 0.1          # [-], the modulus fit's range (further on, cases reach the overlap limit)
  platen_speed: 1.0e-4     # [m/s], the seed's 0.1 mm/s
sweep:
  cor: [0.2, 0.4, 0.6, 0.8, 1.0]   # [-], in (0, 1]
combine: grid
seeds: 3                   # random packings per value
tags: [seed, cor]
