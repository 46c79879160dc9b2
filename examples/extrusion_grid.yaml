# Extrusion grid (seed study): nozzle diameter × needle length, piston force and extruded
# mass per region. NOTE: the `extrusion` scenario is not in the engine yet; until it lands
# the service rejects this spec with 422 at `scenario` (its parameter names may change).
#   gelsweep submit examples/extrusion_grid.yaml --wait
name: extrusion grid
scenario: extrusion
base:
  cor: 0.1                 # [-]
sweep:
  nozzle_diameter: [4.1e-4, 6.0e-4, 8.4e-4]   # [m]: 22G, 20G, 18G needles
  needle_length: [6.35e-3, 12.7e-3, 25.4e-3]  # [m]: 1/4", 1/2", 1"
combine: grid
seeds: 1
tags: [seed, extrusion]
