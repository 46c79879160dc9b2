# Friction sweep (seed study): particle-particle Coulomb friction μ against modulus and
# strength in uniaxial confined compression. Expected: peak stress and modulus rise with μ,
# levelling off once sliding stops being the dominant mechanism.
# Frictional confined specimens reach the overlap limit earlier (μ 0.5 at 5 kPa near strain
# 0.09, docs/scenarios.md "the overlap limit"): such cases fail there and keep their curves to it.
# Size: 6 cases × 3 seeds × ~1000 particles (GPU recommended).
#   gelsweep submit examples/friction_sweep.yaml --wait
name: friction sweep
scenario: compression
base:
  cor: 0.1                 # [-]
  platen_speed: 1.0e-4     # [m/s]
sweep:
  friction: [0.001, 0.1, 0.2, 0.3, 0.4, 0.5]   # μ [-], >= 0
seeds: 3
tags: [seed, friction]
